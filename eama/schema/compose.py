"""The run configuration as `python -m eama.train` composes it, from Python: Hydra's compose API over
conf/, plugins first, then the typed Config (eama.schema.config)."""
from __future__ import annotations

from eama.schema.config import Config
from eama.schema.defaults import CONF_DIR


def compose_config(overrides: list[str] | None = None) -> Config:
    """Compose conf/ with Hydra's compose API (as `python -m eama.train` would) and validate it."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from eama.schema.config import ConfigError, store_hydra_model_defaults
    from eama.utils.plugins import PluginError, load_plugins, plugins_from_argv

    try:  # plugins=[...] first, as the command line does: their archs' options blocks are then composed
        load_plugins(plugins_from_argv(list(overrides or [])))
    except PluginError as err:
        raise ConfigError(f"invalid configuration: {err}") from None
    store_hydra_model_defaults()  # the registered archs' options blocks, registered since import included
    GlobalHydra.instance().clear()
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=list(overrides or []))
    from eama.schema.config import to_config

    return to_config(cfg)
