"""A run's final policies as cross-play keys them, in a file of their own (policies.json beside an exported
run's summary.json): the scenario and arena they were trained in, the matchup and seed, and per team its
arch-training label and the digest of its model and weights.

An export writes it for every finished run, whether or not its weights go with it, so cross-play of an
export keeps the pairings its crossplay.json holds without the weights (docs/results.md: a campaign keeps
the weights of a few runs only). The digest is computed from the weights the export read; a pairing of a
run trained again has another digest and is played again, which needs the weights (restore_weights.sh).
Plain JSON: reading it runs no code and builds no model."""
from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import torch

from eama.envs.settings import TEAMS

POLICIES_FILE = "policies.json"
FORMAT = "eama-policies-v1"


class PoliciesError(ValueError):
    """A policies.json that cannot be read: its one line names the file and what is wrong."""


def model_spec(entry: dict) -> str:
    """A checkpoint team entry's architecture and constructor settings (not the initialisation-only ones)."""
    from eama.storage.checkpoint import INIT_ONLY_KWARGS
    from eama.utils.cli import json_safe

    kwargs = {k: v for k, v in dict(entry.get("model_kwargs") or {}).items() if k not in INIT_ONLY_KWARGS}
    return f"{entry['arch']}|{json.dumps(json_safe(kwargs), sort_keys=True)}"


def weights_digest(model: torch.nn.Module, spec: str = "") -> str:
    """sha256 (16 hex digits) of a model's `spec` (its architecture and constructor settings: a head
    count changes no shape) and its state_dict: names, dtypes, shapes and bytes."""
    h = hashlib.sha256(spec.encode())
    for name, t in sorted(model.state_dict().items()):
        t = t.detach().cpu().contiguous()
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes())
    return h.hexdigest()[:16]


def policies(ck: dict, models: dict[str, tuple[torch.nn.Module, str]] | None = None) -> dict[str, Any]:
    """The policies of a loaded checkpoint (`models`: {team: (model, arch)} already built from it, else built
    here); CheckpointError or ConfigError when it does not build."""
    from eama.schema.config import from_dict
    from eama.storage.checkpoint import env_overrides, team_model
    from eama.studies.sweep import matchup_name, team_training
    from eama.utils.cli import json_safe

    cfg = from_dict(ck["config"], f"checkpoint {ck.get('_path', '<in memory>')!r}")
    models = models or {team: team_model(ck, team) for team in TEAMS}
    teams = {team: {"config": f"{models[team][1]}-{team_training(cfg, team)}",
                    "digest": weights_digest(models[team][0], model_spec(ck["teams"][team]))} for team in TEAMS}
    return {"format": FORMAT, "scenario": ck["scenario"], "arena": json_safe(env_overrides(ck)),
            "matchup": matchup_name(cfg), "seed": cfg.seed, "teams": teams}


def write_policies(ck: dict, run: Path) -> None:
    """`run`/policies.json of the loaded final checkpoint `ck` (the same bytes for the same weights)."""
    from eama.utils.atomic import atomic_file

    with atomic_file(Path(run) / POLICIES_FILE) as f:
        f.write(json.dumps(policies(ck), indent=1, sort_keys=True) + "\n")


def read_policies(run: Path) -> dict[str, Any]:
    """`run`/policies.json, checked: PoliciesError naming the file and what it lacks."""
    path = Path(run) / POLICIES_FILE
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise PoliciesError(f"{str(path)!r}: not readable JSON ({err})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise PoliciesError(f"{str(path)!r}: not an {FORMAT} file (format {doc.get('format') if isinstance(doc, dict) else None!r})")
    lacks = [k for k in ("scenario", "arena", "matchup", "seed", "teams") if k not in doc]
    lacks += [f"teams.{t}.{k}" for t in TEAMS for k in ("config", "digest")
              if not isinstance((doc.get("teams") or {}).get(t), dict) or not doc["teams"][t].get(k)]
    if lacks:
        raise PoliciesError(f"{str(path)!r}: lacks {', '.join(lacks)}")
    wrong = [f"{k} is not {what}" for k, what, ok in (
        ("scenario", "a string", isinstance(doc["scenario"], str)), ("arena", "a mapping", isinstance(doc["arena"], dict)),
        ("matchup", "a string", isinstance(doc["matchup"], str)),
        ("seed", "an integer", isinstance(doc["seed"], int) and not isinstance(doc["seed"], bool))) if not ok]
    if wrong:
        raise PoliciesError(f"{str(path)!r}: {', '.join(wrong)}")
    return doc


__all__ = ["FORMAT", "POLICIES_FILE", "PoliciesError", "model_spec", "policies", "read_policies", "weights_digest",
           "write_policies"]
