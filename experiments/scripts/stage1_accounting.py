"""The ants' stage-1 episode return in two accountings of the same reward, on random actions
(docs/environment.md, row 28):

- eama's: the reward stops at an agent's elimination, so an episode sums to
  10 (|p_spawn|^2 - |p_end|^2) per ant (p_end: where it left the ring, or stood at the end), in the
  authors' squared term; the env's summed rewards give it;
- the public code's as rl_games logs it: the dense reward is paid to every agent every step, the
  eliminated included, and a world is reset one step late, the first step of the next episode paying
  10 (|p_end,previous|^2 - |p_spawn|^2); the episode sum telescopes to 10 (|p_end,previous|^2 - |p_end|^2):
  the stage-1 reward of one move from the previous episode's end to this one's, which the training
  probe's StageOneProbe.reward gives in the env's own terms (either profile).

eama parks an eliminated body, so it earns nothing after its elimination in either accounting here;
in the public arena it stays and may drift (not modelled: a second-order term).

    python experiments/scripts/stage1_accounting.py scenario=2a1b num_envs=32 steps=2500 seed=7 profile=authors
"""
import statistics
import sys

import torch

from eama.envs import make_env
from eama.evaluation.probes import StageOneProbe
from eama.utils.cli import parse_overrides

DEFAULTS = {"scenario": "2a1b", "num_envs": 32, "steps": 2500, "seed": 7, "profile": "authors"}


def returns(scenario: str, num_envs: int, steps: int, seed: int, profile: str = "authors") -> dict[str, list[float]]:
    """Per finished episode, the ants' mean stage-1 return in eama's accounting ("eama", the env's summed
    rewards), in the public one ("public", from positions) and whether it was its world's first ("first":
    there the two agree, the previous episode's end being this one's spawn). An episode cut short by a
    physics reset, or ended without an outcome, is no game and is left out (as the training probe does)."""
    env = make_env(scenario, num_envs=num_envs, seed=seed, profile=profile, ants_reward="stage1")
    probe = StageOneProbe(env.team_sizes, num_envs, profile=env.cfg.profile)
    td = env.reset()
    g = torch.Generator().manual_seed(seed)
    ret = torch.zeros(num_envs, env.team_sizes["ants"], dtype=torch.float64)
    prev_end = td["ants", "observation"][..., :2].double().clone()  # a world's first episode: its spawn
    first = torch.ones(num_envs, dtype=torch.bool)
    out: dict[str, list] = {"eama": [], "public": [], "first": []}
    for step in range(steps):
        for team in ("ants", "bugs"):
            td[team, "action"] = torch.rand(env.action_spec[team, "action"].shape, generator=g) * 2 - 1
        td, nxt = env.step_and_maybe_reset(td)
        n = td["next"]
        ret += n["ants", "reward"][..., 0].double()
        for i in n["done"].reshape(-1).nonzero().flatten().tolist():
            end = n["ants", "observation"][i, :, :2].double()  # own position, frozen at elimination
            if not bool(n["physics_reset"].reshape(-1)[i]) and int(n["outcome"].reshape(-1)[i]) != 0:
                out["eama"].append(float(ret[i].mean()))
                out["public"].append(float(probe.reward(end, prev_end[i]).mean()))
                out["first"].append(bool(first[i]))
            prev_end[i], ret[i], first[i] = end, 0.0, False
        td = nxt
        if (step + 1) % 500 == 0:
            print(f"step {step + 1}/{steps}: {len(out['eama'])} episodes", file=sys.stderr)
    return out


def main(argv: list[str]) -> None:
    args = parse_overrides(argv, DEFAULTS, prog="stage1_accounting", doc=__doc__.split("\n\n")[0])
    r = returns(args["scenario"], args["num_envs"], args["steps"], args["seed"], args["profile"])
    later = [v for v, f in zip(r["public"], r["first"]) if not f]

    def show(xs):
        return f"mean {statistics.mean(xs):+.1f}, sd {statistics.pstdev(xs):.1f}, n {len(xs)}"

    print(f"{args['scenario']} ({args['profile']} profile), random actions, {args['num_envs']} worlds x {args['steps']} steps, "
          f"seed {args['seed']}")
    print(f"ants' stage-1 return per ant and episode, eama's accounting:   {show(r['eama'])}")
    print(f"                                          public accounting:   {show(r['public'])}")
    print(f"                     public, each world's first episode out:   {show(later)}")


if __name__ == "__main__":
    main(sys.argv[1:])
