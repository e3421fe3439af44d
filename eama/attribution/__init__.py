"""Three-stage integrated-gradients attribution of MultiAgentTransformer decisions.

ig / paths / quadrature: the generic engine; stages: Stage 1-3 and the deletion check on
observation tensors; layout: observation index names and quaternion groups; rollout:
observations from the environment for the single / case / aggregate modes; figures, summary:
heatmaps and the paper-style text; synthetic: tiny checkpoints for tests and notebooks.
runner: the stage registry (Stage, register_stage, STAGES) and batched aggregation; pipeline:
the library entry point (run, single / case_study / aggregate) over options (AttributionConfig)
and samples (the rows each mode draws); outputs: the summary text and figures it writes.
eama.attribute is the key=value CLI over pipeline.
"""
from eama.attribution.ig import endpoint_gap, integrated_gradients, path_chunks
from eama.attribution.paths import LinearPath, SlerpPath
from eama.attribution.pipeline import AttributionConfig, AttributionError, AttributionResult, Samples
from eama.attribution.quadrature import RULES, quadrature
from eama.attribution.runner import STAGES, Stage, StageSettings, register_stage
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

__all__ = ["AttributionConfig", "AttributionError", "AttributionResult", "Samples", "STAGES", "Stage", "StageSettings",
           "register_stage", "endpoint_gap", "integrated_gradients", "path_chunks", "LinearPath", "SlerpPath", "RULES", "quadrature",
           "DeletionSets", "Stage1Result", "Stage3Result", "action_logit_mask", "deletion_check", "deletion_sets", "stage1",
           "stage2", "stage3", "top_dims"]
