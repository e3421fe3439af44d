"""Plugins: modules outside eama that register an architecture, a team learner, a reward term or an
attribution stage, imported before a configuration is read.

    python -m eama.train plugins=[my_pkg.my_arch] teams.ants.arch=my_arch teams.ants.my_arch.hidden=32

`plugins` is a key of the configuration (conf/config.yaml): a list of importable module names
(on sys.path, e.g. through PYTHONPATH, or installed). It is saved with the run, but a stored file (a
checkpoint, a run's config.json) never imports code: a resume, an evaluation, an attribution or a
report of the run names its plugins again (`plugins=[...]` on any command that reads runs), and a
file naming one this process has not imported is refused with a line saying which
(`require_imported`). An installed package can name its plugins once instead, as entry points of the
group "eama.plugins" in its pyproject.toml:

    [project.entry-points."eama.plugins"]
    my_arch = "my_pkg.my_arch"

Those are imported in every process that reads a configuration or builds a model from a checkpoint
(installing a package is the user's own act of trust).
A module is imported once per process; importing it is what registers its code (the registries'
decorators run at import).
"""
from __future__ import annotations

import importlib
import importlib.metadata
import sys
from typing import Any

ENTRY_POINT_GROUP = "eama.plugins"
_ENTRY_POINTS_LOADED = False


class PluginError(ValueError):
    """A plugin that cannot be imported (a bad name, or a module failing on import)."""


def _import(name: str, what: str) -> None:
    try:
        importlib.import_module(name)
    except ModuleNotFoundError as err:
        if err.name and (name == err.name or name.startswith(err.name + ".")):  # the plugin itself is missing
            raise PluginError(f"{what}: cannot import {name!r} ({err}); expected an importable module name "
                              "(on sys.path, e.g. through PYTHONPATH, or installed)") from None
        raise PluginError(f"{what}: module {name!r} failed on import: {type(err).__name__}: {err}") from None
    except Exception as err:  # noqa: BLE001 - any error of outside code, named on one line
        raise PluginError(f"{what}: module {name!r} failed on import: {type(err).__name__}: {err}") from None


def load_entry_points() -> list[str]:
    """Import the modules of the installed "eama.plugins" entry points (once per process)."""
    global _ENTRY_POINTS_LOADED
    if _ENTRY_POINTS_LOADED:
        return []
    _ENTRY_POINTS_LOADED = True
    names = []
    for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        _import(ep.module, f"entry point {ep.name!r} of group {ENTRY_POINT_GROUP!r}")
        names.append(ep.module)
    return names


def load_plugins(names: Any = ()) -> list[str]:
    """Import the installed entry points' modules and then each module of `names` (the config's
    `plugins`); PluginError with one line naming what is wrong. Returns the modules of `names`."""
    names = _names(names)
    load_entry_points()
    for name in names:
        _import(name, f"plugins={names!r}")
    return names


def _names(names: Any) -> list[str]:
    if not isinstance(names, (list, tuple)) or not all(isinstance(n, str) and n.strip() for n in names):
        raise PluginError(f"plugins={names!r}: expected a list of module names, e.g. plugins=[my_pkg.my_arch]")
    return list(names)


def require_imported(names: Any, source: str) -> None:
    """PluginError unless every plugin module that a stored file (`source`: a checkpoint, a run's
    config) names is imported already, by the command line's plugins=[...] or an entry point: a file
    one is handed must not choose what code runs."""
    names = _names(names)
    load_entry_points()
    missing = [n for n in names if n not in sys.modules]
    if missing:
        raise PluginError(f"{source} was made with plugin module(s) {', '.join(missing)}, not imported here (a stored "
                          f"file never imports code); pass plugins=[{','.join(missing)}] if you trust them")


def plugins_from_argv(argv: list[str]) -> list[str]:
    """The module names of a `plugins=[...]` command-line argument (Hydra's syntax), [] without one."""
    given = [a for a in argv if a.lstrip("+").startswith("plugins=")]
    if not given:
        return []
    from hydra.core.override_parser.overrides_parser import OverridesParser

    try:
        value = OverridesParser.create().parse_overrides(given[-1:])[0].value()
    except Exception as err:  # noqa: BLE001 - Hydra's parser errors span lines
        raise PluginError(f"{given[-1]!r}: expected plugins=[module, ...] ({type(err).__name__})") from None
    return list(value) if isinstance(value, (list, tuple)) else value


__all__ = ["ENTRY_POINT_GROUP", "PluginError", "load_entry_points", "load_plugins", "plugins_from_argv", "require_imported"]
