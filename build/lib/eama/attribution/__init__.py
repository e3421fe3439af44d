"""Three-stage integrated-gradients attribution of MultiAgentTransformer decisions.

ig / paths / quadrature: the generic engine; stages: Stage 1-3 and the deletion check on
observation tensors; layout: observation index names and quaternion groups; rollout:
observations from the environment for the single / case / aggregate modes; figures, summary:
heatmaps and the paper-style text; synthetic: tiny checkpoints for tests and notebooks.
"""
from eama.attribution.ig import endpoint_gap, integrated_gradients, path_chunks
from eama.attribution.paths import LinearPath, SlerpPath
from eama.attribution.quadrature import RULES, quadrature
from eama.attribution.stages import (
                                     DeletionSets,
                                     Stage1Result,
                                     Stage3Result,
                                     action_logit_mask,
                                     deletion_check,
                                     deletion_sets,
                                     stage1,
                                     stage2,
                                     stage3,
                                     top_dims,
)

__all__ = ["endpoint_gap", "integrated_gradients", "path_chunks", "LinearPath", "SlerpPath", "RULES", "quadrature",
           "DeletionSets", "Stage1Result", "Stage3Result", "action_logit_mask", "deletion_check", "deletion_sets", "stage1",
           "stage2", "stage3", "top_dims"]
