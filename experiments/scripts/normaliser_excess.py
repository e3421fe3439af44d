"""How often a trained policy's standardised observations pass +-5, the bound rl_games' normaliser
clamps them to and eama's (before 2026-12-24, and every committed campaign run) did not (docs/training.md,
"Observation normalisation"; docs/environment.md, row 29). Plays deterministic episodes of a run's two
teams in its training arena and reads each team's inputs through its own normaliser.

    python experiments/scripts/normaliser_excess.py run=<run folder> episodes=16 num_envs=16 seed=0

Prints, per team: the share of live agent-steps with at least one feature beyond +-5, the share of
feature values beyond it, the largest |z| and the features that pass most often (A.7 indices).
"""
import sys

import torch
from tensordict.nn import TensorDictSequential

from eama.envs import make_env
from eama.envs.episodes import play
from eama.evaluation.play import resolve_arena
from eama.models.policy import team_modules
from eama.storage.checkpoint import load_checkpoint, team_model
from eama.utils.cli import parse_overrides

DEFAULTS = {"run": "", "episodes": 16, "num_envs": 16, "seed": 0, "bound": 5.0}


class Recorder(torch.nn.Module):
    """Passes the batch on; keeps each team's live observations as its normaliser standardises them."""

    def __init__(self, norms: dict):
        super().__init__()
        self.norms, self.z = norms, {t: [] for t in norms}

    def forward(self, td):
        for t, norm in self.norms.items():
            alive = td[t, "info", "alive"][..., 0].bool()
            x = td[t, "observation"][alive]
            self.z[t].append(norm.standardize(x).abs())
        return td


def excess(run: str, episodes: int, num_envs: int, seed: int, bound: float) -> dict[str, dict]:
    torch.manual_seed(seed)  # the arena's spawns draw from torch's generator (as eama.evaluate seeds it)
    ck = load_checkpoint(run)
    overrides, _ = resolve_arena({"ants": ck, "bugs": ck})
    models = {t: team_model(ck, t)[0].eval() for t in ("ants", "bugs")}  # each built once: its actor reads it
    rec = Recorder({t: m.obs_norm for t, m in models.items()})
    policy = TensorDictSequential(rec, *(team_modules(m, t)[0] for t, m in models.items()))
    env = make_env(ck["scenario"], num_envs=num_envs, seed=seed, **overrides)
    try:
        with torch.no_grad():
            play(env, policy, episodes)
    finally:
        env.close()
    out = {}
    for t, zs in rec.z.items():
        z = torch.cat(zs)
        over = z > bound
        top = over.float().mean(0).topk(3)
        out[t] = {"agent_steps": int(z.shape[0]), "steps_over": float(over.any(-1).float().mean()),
                  "values_over": float(over.float().mean()), "max_z": float(z.max()),
                  "top_features": [(int(i), round(float(v), 4)) for v, i in zip(top.values, top.indices)]}
    return out


def main(argv: list[str]) -> None:
    args = parse_overrides(argv, DEFAULTS, prog="normaliser_excess", doc=__doc__.split("\n\n")[0])
    if not args["run"]:
        raise SystemExit("normaliser_excess: run= is required (a run folder or checkpoint)")
    r = excess(args["run"], args["episodes"], args["num_envs"], args["seed"], args["bound"])
    print(f"{args['run']}: {args['episodes']} deterministic episodes, {args['num_envs']} worlds, seed {args['seed']}")
    for t, v in r.items():
        print(f"  {t}: {v['agent_steps']} live agent-steps; {100 * v['steps_over']:.2f}% with a feature beyond "
              f"+-{args['bound']:g}, {100 * v['values_over']:.3f}% of values; max |z| {v['max_z']:.1f}; "
              f"most often (feature, share): {v['top_features']}")


if __name__ == "__main__":
    main(sys.argv[1:])
