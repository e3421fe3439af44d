"""The run configuration's defaults, read from conf/ (the one source of defaults): conf/config.yaml
and the group files its defaults list names, merged in that list's order as Hydra composes them,
without the presets that change them on purpose (profile, experiment) and the generated model
options (team_models: their defaults are the options dataclasses beside each model). The dataclasses
of eama.schema take every default from here, so `Config()` built in Python is the YAML's."""
from __future__ import annotations

import copy
import importlib.resources
from functools import lru_cache
from pathlib import Path
from typing import Any

from omegaconf import OmegaConf

# The top-level conf/ folder, shipped as the package eama.conf
CONF_DIR = Path(str(importlib.resources.files("eama.conf")))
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
