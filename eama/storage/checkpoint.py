"""Checkpoints in the project format "eama-checkpoint-v1", written atomically.

{"format": "eama-checkpoint-v1", "scenario": "3a2b", "num_ants": 3, "num_bugs": 2,
 "config": plain dict (eama.schema.config.Config.to_dict()),
 "teams": {team: {"arch": "mat"|"mlp", "model_kwargs": {...}, "model_state": state_dict,
                  "init_model_state": state_dict at initialisation, "optimizer_state": ...,
                  "value_norm_state": ..., "lr": float, "frozen": bool}},
 "counters": {"epoch", "frames", "phase_index", "phase_epoch", "episodes", ...},
 "rng": {"torch", "numpy", "python"}, "run_dir": str,
 "carry": the episodes in flight mid-phase, for a resume that goes on with them (eama/training/carry.py),
          or None}

A checkpoint is written to a temporary file in the same folder, fsync'ed, then `os.replace`d
over the target: a reader never sees a half-written file, even if the writer is killed.

A checkpoint holds tensors and plain data only, and every read goes through `read_file`:
`torch.load(weights_only=True)`, so a file whose pickle would call anything (a planted `exec`)
is refused before any of it runs. The RNG states are stored as a tensor and plain lists; files
written before that hold numpy's state as an array, which loads through an allowlist of numpy's
array reconstruction only (`LEGACY_GLOBALS`).
"""
from __future__ import annotations

import os
import pickle
import random
import re
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

from eama.schema.compat import LEGACY_PROFILE, LEGACY_REVISION, flat_env_overrides, upgrade_config_dict
from eama.utils import faults
from eama.utils.atomic import atomic_file

FORMAT = "eama-checkpoint-v1"
REQUIRED = ("format", "scenario", "num_ants", "num_bugs", "config", "teams")
TEAM_REQUIRED = ("arch", "model_kwargs", "model_state", "init_model_state")


class CheckpointError(ValueError):
    """A checkpoint is missing, unreadable, of another format, or built for another scenario."""


# What checkpoints written before plain data need beyond tensors and plain data: numpy's uint32 key
# array of their RNG state and numpy number scalars (formation metrics in phase results). Numbers
# only: an object dtype, the one that could rebuild arbitrary objects, is not among them.
_NUMBER_DTYPES = (np.uint32, np.float64, np.float32, np.int64, np.int32, np.bool_)
LEGACY_GLOBALS = [np._core.multiarray._reconstruct, np._core.multiarray.scalar, np.ndarray, np.dtype,
                  *(type(np.dtype(t)) for t in _NUMBER_DTYPES)]


def plain_data(value: Any) -> Any:
    """`value` with numpy scalars as Python numbers and numpy arrays as tensors (what a checkpoint
    stores must load with weights_only and no allowlist), through dicts, lists and tuples."""
    if isinstance(value, dict):
        return {k: plain_data(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(plain_data(v) for v in value)
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return torch.from_numpy(value.copy())
    return value


def _unpickler_reason(detail: str) -> str:
    """The restricted unpickler's own reason within torch's long message (its first line after
    "WeightsUnpickler error:"), or the message's first line."""
    tail = detail.split("WeightsUnpickler error:", 1)[-1]
    lines = [line.strip() for line in tail.splitlines() if line.strip()]
    return lines[0] if lines else type(detail).__name__


def read_file(path: str | os.PathLike, mmap: bool = False) -> Any:
    """A .pt file's content, read without running any code it carries (module docstring);
    CheckpointError naming the file when it cannot be read or holds anything but data. `mmap`: tensors
    are mapped, not read, until used (a look at the counters costs the pickle, not the weights)."""
    try:
        with torch.serialization.safe_globals(LEGACY_GLOBALS):
            return torch.load(path, map_location="cpu", weights_only=True, mmap=mmap)
    except pickle.UnpicklingError as err:
        reason = _unpickler_reason(str(err))
        blocked = re.search(r"unsupported GLOBAL (\S+) whose module \S+ is blocked", str(err))
        if blocked:  # a function of a module torch refuses outright (os, subprocess, ...): code
            what = f"GLOBAL {blocked.group(1)}"
        elif reason.startswith("Unsupported global: "):  # a function or class to call: code
            what = reason.removeprefix("Unsupported global: ").split(" was not")[0]
        elif reason.startswith("Can only build") and "but got " in reason:  # an object of a class not allowed
            what = reason.split("but got ")[1]
        else:  # not a pickle the restricted reader understands: a broken or foreign file
            raise CheckpointError(f"checkpoint {str(path)!r} is corrupt or not a torch file ({reason})") from None
        raise CheckpointError(f"checkpoint {str(path)!r} holds code, not only data ({what}); refused without "
                              "running it (eama checkpoints hold tensors and plain data only)") from None
    except Exception as err:  # noqa: BLE001 - anything a torn or foreign file makes the reader raise
        raise CheckpointError(f"checkpoint {str(path)!r} is corrupt or not a torch file: "
                              f"{str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__}") from None


def checkpoint_epoch(path: str | os.PathLike) -> int:
    """The epoch a checkpoint was saved at, its weights left on disk; CheckpointError naming the file
    when it cannot be read or has no counters (e.g. an export's weights-only file). Only torch's zip
    format can be mapped; an older file is read whole."""
    content = read_file(path, mmap=zipfile.is_zipfile(path))
    try:
        return int(content["counters"]["epoch"])
    except (KeyError, TypeError, ValueError):
        raise CheckpointError(f"checkpoint {str(path)!r} has no counters.epoch: it holds weights, not a training "
                              "run's state") from None


def run_label(path: str | Path) -> str:
    """A checkpoint's name for output folders: its run folder's, with the file's stem (every run's
    checkpoint is checkpoints/last.pt); a run folder or a loose file: its own name."""
    p = Path(path)
    return f"{p.parent.parent.name}-{p.stem}" if p.parent.name == "checkpoints" else p.stem


def nonfinite_weights(payload: dict) -> list[str]:
    """'team/name' of every model weight or buffer holding NaN/inf in a checkpoint payload."""
    bad = []
    for team, entry in (payload.get("teams") or {}).items():
        for name, v in (entry.get("model_state") or {}).items():
            if torch.is_tensor(v) and v.is_floating_point() and not bool(torch.isfinite(v).all()):
                bad.append(f"{team}/{name}")
    return bad


def save_checkpoint(payload: dict, path: str | os.PathLike) -> Path:
    """Write `payload` atomically to `path`; refuses (CheckpointError) weights holding NaN/inf, so
    that a diverged model never replaces a good checkpoint."""
    path = Path(path)
    bad = nonfinite_weights(payload)
    if bad:
        raise CheckpointError(f"not writing {str(path)!r}: model weights hold NaN/inf ({', '.join(bad[:4])}"
                              f"{', ...' if len(bad) > 4 else ''}); the previous checkpoint is left as it was")
    payload = plain_data(payload)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_file(path, "wb") as f:
            torch.save(payload, f)
            f.flush()  # the whole checkpoint is in its temp file when a test kills the writer here
            faults.point("ckpt_write", (payload.get("counters") or {}).get("epoch", -1))  # test hook (eama.utils.faults)
    except (OSError, RuntimeError) as err:  # disk full, quota, a folder gone: torch wraps some as RuntimeError
        reason = getattr(err, "strerror", None) or str(err).strip().splitlines()[-1]
        kept = (f"the last good checkpoint {str(path)!r} is left as it was" if path.is_file()
                else "no earlier checkpoint is there")
        raise CheckpointError(f"could not write checkpoint {str(path)!r} ({reason}); {kept}") from None
    return path


def resolve_checkpoint_path(path: str | os.PathLike) -> Path:
    """A checkpoint file, a run folder (-> its checkpoints/last.pt) or that checkpoints/ folder itself."""
    p = Path(path)
    if p.name.startswith(".") and p.name.endswith(".tmp"):
        raise CheckpointError(f"{str(p)!r} is the temp file of an interrupted checkpoint write, never a checkpoint; "
                              "use the checkpoints/<name>.pt next to it (resume= removes such files)")
    if p.is_dir():
        cand = p / "checkpoints" / "last.pt"
        if p.name == "checkpoints" and (p / "last.pt").is_file():  # the run's checkpoints/ folder itself
            cand = p / "last.pt"
        if not cand.is_file():
            raise CheckpointError(f"run folder {str(p)!r} has no checkpoints/last.pt")
        return cand
    if not p.is_file():
        raise CheckpointError(f"checkpoint {str(p)!r} does not exist")
    return p


def load_checkpoint(path: str | os.PathLike, scenario: str | None = None, teams: list[str] | None = None) -> dict:
    """Load and check a checkpoint; `scenario` / `teams` (if given) must match. Raises CheckpointError."""
    p = resolve_checkpoint_path(path)
    ckpt = read_file(p)
    check_checkpoint(ckpt, scenario, teams, where=str(p))
    ckpt["_path"] = str(p)
    return ckpt


def check_checkpoint(ckpt: Any, scenario: str | None = None, teams: list[str] | None = None,
                     where: str = "<in memory>") -> dict:
    """The checks of `load_checkpoint` on an already loaded object (`where` names it in messages)."""
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT:
        got = ckpt.get("format") if isinstance(ckpt, dict) else type(ckpt).__name__
        raise CheckpointError(f"checkpoint {where!r} has format {got!r}; expected {FORMAT!r}")
    missing = [k for k in REQUIRED if k not in ckpt]
    if missing:
        raise CheckpointError(f"checkpoint {where!r} lacks {missing}")
    if scenario is not None and ckpt["scenario"] != scenario:
        raise CheckpointError(
            f"checkpoint {where!r} was built for scenario {ckpt['scenario']!r}, this run is {scenario!r} "
            "(observation sizes differ between scenarios)")
    for team in teams or []:
        if team not in ckpt["teams"]:
            raise CheckpointError(f"checkpoint {where!r} has no team {team!r}; it holds {sorted(ckpt['teams'])}")
        lack = [k for k in TEAM_REQUIRED if k not in ckpt["teams"][team]]
        if lack:
            raise CheckpointError(f"checkpoint {where!r} team {team!r} lacks {lack}")
    return ckpt




def checkpoint_profile(ckpt: dict) -> str | None:
    """The arena profile the checkpoint was trained in (config.profile); None for a checkpoint with
    no training config at all (synthetic or hand-built: no arena recorded)."""
    config = ckpt.get("config") or {}
    if "scenario" not in config:  # not a training run's config
        return None
    return str(config.get("profile", LEGACY_PROFILE))


def checkpoint_revision(ckpt: dict) -> int | None:
    """The revision of its arena profile the checkpoint was trained in (config.arena_revision; 1 for
    checkpoints from before revisions existed); None where no arena is recorded."""
    config = ckpt.get("config") or {}
    if "scenario" not in config:
        return None

    revision = config.get("arena_revision", LEGACY_REVISION)
    return LEGACY_REVISION if revision is None else int(revision)


def check_arena(ckpt: dict, profile: str, revision: int | None, what: str) -> None:
    """CheckpointError when the checkpoint was trained in another arena than (profile, revision),
    naming both; `what` names the setting that loads it (e.g. "teams.ants.init_from")."""
    check_profile(ckpt, profile)
    have = checkpoint_revision(ckpt)
    if revision is not None and have is not None and have != revision:
        raise CheckpointError(f"{what}={ckpt.get('_path', '<in memory>')!r} was trained in revision {have} of the "
                              f"{profile!r} arena, this run is revision {revision}; pass arena_revision={have} to "
                              f"train in its arena, or a checkpoint trained in revision {revision}")


def check_profile(ckpt: dict, profile: str | None, what: str = "profile") -> None:
    """CheckpointError when `profile` (if given) is not the checkpoint's arena profile."""
    have = checkpoint_profile(ckpt)
    if profile and have is not None and profile != have:
        raise CheckpointError(f"checkpoint {ckpt.get('_path', '<in memory>')!r} was trained in the {have!r} arena "
                              f"profile, but {what}={profile!r} was asked for; use {what}={have} (or leave it out), "
                              "or a checkpoint trained in that profile")


def env_overrides(ckpt: dict) -> dict[str, Any]:
    """The `make_env` arguments of the arena the checkpoint was trained in: its profile, revision and its
    config's env section (config.scenario.env in checkpoints written before it; eama.schema.compat.upgrade_config_dict),
    without how its worlds were stepped (ARENA_IGNORED: the backend, the thread count): a run trained on
    MuJoCo Warp plays on the C backend here unless the command asks for Warp."""
    from eama.envs.settings import ARENA_IGNORED

    over = flat_env_overrides(upgrade_config_dict(ckpt.get("config") or {}).get("env") or {})
    over = {k: v for k, v in over.items() if k.replace("__", ".") not in ARENA_IGNORED}
    profile = checkpoint_profile(ckpt)
    return over if profile is None else {"profile": profile, "revision": checkpoint_revision(ckpt), **over}


def seed_rngs(seed: int) -> None:
    """Seed torch's, numpy's and python's global generators, the three `rng_state` holds."""
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def rng_state() -> dict[str, Any]:
    """torch's, numpy's and python's global RNG states as a tensor and plain lists (loadable with
    weights_only)."""
    name, keys, pos, has_gauss, cached = np.random.get_state()
    version, internal, gauss = random.getstate()
    return {"torch": torch.get_rng_state(),
            "numpy": {"bit_generator": str(name), "keys": torch.from_numpy(keys.astype(np.int64)), "pos": int(pos),
                      "has_gauss": int(has_gauss), "cached_gaussian": float(cached)},
            "python": [int(version), list(internal), gauss],
            # a learner on a GPU samples its actions there: its generators too (absent on the CPU path)
            **({"torch_cuda": torch.cuda.get_rng_state_all()} if torch.cuda.is_initialized() else {})}


def set_rng_state(state: dict[str, Any]) -> None:
    """Restore `rng_state()`'s states, or those of checkpoints written before it (numpy's and
    python's own tuples)."""
    torch.set_rng_state(state["torch"])
    if "torch_cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["torch_cuda"])
    npy = state["numpy"]
    if isinstance(npy, dict):
        npy = (npy["bit_generator"], np.asarray(npy["keys"], dtype=np.int64).astype(np.uint32), npy["pos"],
               npy["has_gauss"], npy["cached_gaussian"])
    np.random.set_state(npy)
    version, internal, gauss = state["python"]
    random.setstate((version, tuple(internal), gauss))


def team_model(ckpt: dict, team: str, which: str = "model_state") -> tuple[torch.nn.Module, str]:
    """(model with `which` weights loaded, arch) of `team`; `which` is model_state or init_model_state."""
    from eama.models import build_model
    from eama.utils.plugins import PluginError, require_imported

    entry = ckpt["teams"][team]
    where = ckpt.get("_path", "<in memory>")
    try:  # the run's outside archs must be imported already: a checkpoint never imports code (eama/utils/plugins.py)
        require_imported((ckpt.get("config") or {}).get("plugins", []), f"checkpoint {where!r}")
    except PluginError as err:
        raise CheckpointError(str(err)) from None
    try:
        model = build_model(entry["arch"], entry["model_kwargs"])
        model.load_state_dict(entry[which])
    except (RuntimeError, TypeError, ValueError, KeyError) as err:  # e.g. hand-edited model_kwargs
        first = str(err).strip().splitlines()
        detail = "; ".join(line.strip() for line in first[:3]) if first else type(err).__name__
        raise CheckpointError(f"checkpoint {where!r} team {team!r}: its {which} does not fit the {entry.get('arch')!r} "
                              f"model its model_kwargs build ({detail})") from None
    return model, entry["arch"]


INIT_ONLY_KWARGS = frozenset({"std_init"})  # model kwargs that only shape the initialisation


def load_team_weights(pol, entry: dict, team: str, source: str | None = None) -> None:
    """Load a checkpoint team entry's weights into the TeamPolicy `pol`; CheckpointError if the models differ.

    Constructor kwargs in INIT_ONLY_KWARGS (std_init: the initial log-std, overwritten by the
    loaded weights) are not compared; checkpoints written by mat_checkpoint() omit them. A kwarg a
    checkpoint lacks (stored before the option existed) compares as the constructor's default.
    """
    from eama.models import full_model_kwargs

    where = f" ({source})" if source else ""
    ck_kw, cfg_kw = ({k: v for k, v in full_model_kwargs(arch, kw).items() if k not in INIT_ONLY_KWARGS}
                     for arch, kw in ((entry["arch"], entry["model_kwargs"]), (pol.arch, pol.model_kwargs)))
    if ck_kw != cfg_kw:
        diff = {k: (ck_kw.get(k), cfg_kw.get(k)) for k in set(ck_kw) | set(cfg_kw) if ck_kw.get(k) != cfg_kw.get(k)}
        raise CheckpointError(f"team {team!r}{where}: checkpoint model differs from this config's "
                              f"(checkpoint, config): {diff}")
    try:
        pol.model.load_state_dict(entry["model_state"])
    except RuntimeError as err:
        raise CheckpointError(f"team {team!r}{where}: checkpoint weights do not fit this config's model: "
                              f"{err}") from None


def mat_from_checkpoint(ckpt_or_path, team: str):
    """(trained_model, init_model) of a MAT `team` ("ants"/"bugs"), both in eval mode on CPU.

    `ckpt_or_path`: a path or run folder (read with `load_checkpoint`) or an already loaded
    checkpoint dict (checked the same way). Raises `CheckpointError` (a ValueError) for a
    missing/corrupt/foreign checkpoint or team, ValueError for a non-MAT team.
    The init model carries the parameters saved at initialisation (the Stage-1 baseline); it
    shares the trained model's observation normaliser, so both see identical normalised inputs.
    """
    if isinstance(ckpt_or_path, dict):
        ckpt = check_checkpoint(ckpt_or_path, teams=[team])
    else:
        ckpt = load_checkpoint(ckpt_or_path, teams=[team])
    arch = ckpt["teams"][team]["arch"]
    if arch != "mat":
        raise ValueError(f"team {team!r} has arch {arch!r}; attribution needs arch 'mat'")
    trained, _ = team_model(ckpt, team, "model_state")
    init, _ = team_model(ckpt, team, "init_model_state")
    # The normaliser is a data statistic, not a learned parameter: use the trained one in both.
    init.obs_norm.load_state_dict(trained.obs_norm.state_dict())
    return trained.eval(), init.eval()


def mat_checkpoint(trained, init, scenario: str, num_ants: int, num_bugs: int, team: str = "ants",
                   config: dict | None = None, other_teams: dict | None = None) -> dict:
    """A checkpoint dict in the project format (FORMAT) holding one MAT team (trained and init
    `MultiAgentTransformer`s; used for synthetic checkpoints, tests and notebooks)."""
    teams = dict(other_teams or {})
    teams[team] = {"arch": "mat", "model_kwargs": trained.model_kwargs(),
                   "model_state": trained.state_dict(), "init_model_state": init.state_dict()}
    return {"format": FORMAT, "scenario": scenario, "num_ants": num_ants, "num_bugs": num_bugs,
            "config": dict(config or {}), "teams": teams}
