"""The run configuration's defaults, read from conf/ (the one source of defaults): conf/config.yaml
and the group files its defaults list names, merged in that list's order as Hydra composes them,
without the presets that change them on purpose (profile, experiment) and the generated model
options (team_models: their defaults are the options dataclasses beside each model). The dataclasses
of eama.schema take every default from here, so `Config()` built in Python is the YAML's."""
from __future__ import annotations

import copy
import importlib.util
from functools import lru_cache
from pathlib import Path
from typing import Any

from omegaconf import OmegaConf


def conf_dir_problem(package_dir: Path, conf_dir: Path) -> str | None:
    """Why `conf_dir` is not the configuration of the eama at `package_dir` (None when it is): a wheel
    ships it as eama/conf, a checkout keeps it as conf/ beside eama/. An interpreter whose editable
    install is of another checkout (a second git worktree run with the first one's venv) would pair
    this code with that checkout's defaults, silently."""
    package_dir, conf_dir = package_dir.resolve(), conf_dir.resolve()
    if conf_dir in (package_dir / "conf", package_dir.parent / "conf"):
        return None
    return (f"eama at {package_dir.parent} would read its configuration from {conf_dir}, another checkout's "
            "(this interpreter's editable install is of that one); install this checkout into its own "
            "environment (make install there) or run from the other")


# The top-level conf/ folder, shipped as the package eama.conf
CONF_DIR = Path(importlib.util.find_spec("eama.conf").submodule_search_locations[0])
if (_problem := conf_dir_problem(Path(__file__).resolve().parents[1], CONF_DIR)) is not None:
    raise SystemExit(f"eama: {_problem}")  # before any default is read from the wrong place
PRESETS = ("profile", "experiment")  # groups that override defaults on purpose: not defaults themselves


def _is_global(path: Path) -> bool:
    return any(line.strip() == "# @package _global_" for line in path.read_text().splitlines()[:3])


@lru_cache(maxsize=1)
def base_defaults() -> dict[str, Any]:
    """The merged YAML as a plain dict (interpolations left as written)."""
    root = OmegaConf.load(CONF_DIR / "config.yaml")
    entries = root.pop("defaults")
    root.pop("hydra", None)
    merged = OmegaConf.create()
    for entry in entries:
        if entry == "_self_":
            merged = OmegaConf.merge(merged, root)
        if not hasattr(entry, "items"):  # _self_ (above) or team_models (generated)
            continue
        ((group, name),) = entry.items()
        if group.startswith("override ") or name is None or group in PRESETS:
            continue
        path = CONF_DIR / group / f"{name}.yaml"
        node = OmegaConf.load(path)
        merged = OmegaConf.merge(merged, node if _is_global(path) else {group: node})
    return OmegaConf.to_container(merged, resolve=False)


def defaults_of(key: str):
    """A dataclass default_factory for a list or mapping default: a fresh copy of it per instance."""
    return lambda: copy.deepcopy(default(key))


def default(key: str) -> Any:
    """The default of dotted `key` (e.g. "algo.lr"). A value Hydra interpolates (`${experiment}`) has no
    value before composition: None, which the dataclass resolves (Config.__post_init__)."""
    node: Any = base_defaults()
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            raise KeyError(f"conf/ sets no default for {key!r}: add it to conf/config.yaml or its group file")
        node = node[part]
    if isinstance(node, str) and "${" in node:
        return None
    return node
