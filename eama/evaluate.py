"""`python -m eama.evaluate ants=CKPT bugs=CKPT episodes=32`: deterministic episodes, win rates with CIs.

Any pair of team checkpoints (same scenario) can meet: `ants=runs/a/checkpoints/last.pt bugs=runs/b/...`;
`checkpoint=X` takes both teams from one file. The match is played in the arena both were trained in
(their `config.env` overrides); checkpoints from different arenas are refused unless
`arena=ants` or `arena=bugs` picks one. Actions are the policies' means
(set_exploration_type(DETERMINISTIC)); resets stay random (seeded), so episodes differ.
Writes the episode video / snapshot strip with `eama.envs.render` when that module exists.
"""
import json
import sys
from pathlib import Path

from eama.evaluation.play import evaluate_checkpoints, format_summary
from eama.utils.cli import json_safe, parse_overrides, signature_defaults

# the library's defaults (eama.evaluation.play.evaluate_checkpoints; None shown as empty), plus the command's own
DEFAULTS = {"checkpoint": "", "ants": "", "bugs": "",
            **signature_defaults(evaluate_checkpoints, skip=("env_overrides", "progress")), "json": ""}


HELP = {"checkpoint": "a checkpoint or run folder for both teams", "ants": "the ants' checkpoint or run folder",
        "bugs": "the bugs' checkpoint or run folder", "episodes": "deterministic episodes to play",
        "num_envs": "worlds played at once (with `seed` it picks the resets: other worlds, other episodes)",
        "seed": "the resets' seed",
        "reward": "the reward preset the returns are summed in (the win rates do not depend on it)",
        "video": "write an episode's video and snapshot strip", "out": "video folder (empty: outputs/evaluate/...)",
        "arena": "ants | bugs: whose arena when the two were trained in different ones",
        "profile": "the arena profile both must have been trained in (empty: not checked)",
        "json": "also write the whole summary to this file"}


def main(argv: list[str] | None = None) -> None:
    args = parse_overrides(list(sys.argv[1:] if argv is None else argv), DEFAULTS, prog="eama.evaluate",
                           helps=HELP, doc=__doc__.split("\n\n")[0], plugins=True)
    ants = args["ants"] or args["checkpoint"]
    bugs = args["bugs"] or args["checkpoint"]
    if not ants or not bugs:
        raise SystemExit("eama.evaluate: give checkpoint=PATH (both teams) or ants=PATH bugs=PATH; "
                         "a PATH may be a run folder (its checkpoints/last.pt)")
    from eama.storage.checkpoint import CheckpointError

    if args["json"]:  # before the episodes, not after them
        target = Path(args["json"])
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise SystemExit(f"eama.evaluate: json={args['json']!r}: cannot make its folder ({err})") from None
        if target.is_dir():
            raise SystemExit(f"eama.evaluate: json={args['json']!r} is a folder; expected a file path")
    try:
        s = evaluate_checkpoints(ants, bugs, args["episodes"], args["num_envs"], args["seed"], args["reward"],
                                 args["video"], args["out"] or None, arena=args["arena"] or None,
                                 profile=args["profile"] or None, progress=True)
    except (CheckpointError, ValueError) as err:
        raise SystemExit(f"eama.evaluate: {err}") from None
    print(format_summary(s))
    s = json_safe(s)  # strict JSON: a rate over 0 counted episodes is null, not NaN
    print(json.dumps({k: v for k, v in s.items() if k != "results"}, allow_nan=False))
    if args["json"]:
        Path(args["json"]).write_text(json.dumps(s, indent=1, allow_nan=False))


if __name__ == "__main__":
    main()
