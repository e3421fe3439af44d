"""Team policies: `make_team_policy(arch, team, env_or_specs, **kwargs)` builds a registered model from specs.

eama.models is a leaf: it imports nothing from eama outside eama.models but the toolbox eama.utils. The architectures are
registered in eama.models.registry (the team-model contract is written there).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

from torch import nn

from eama.models.registry import get_model, model_spec, register_model, registered_models


def __getattr__(name: str):
    if name == "ARCHS":  # the registered arch names (computed: a model registered later is included)
        return registered_models()
    raise AttributeError(f"module 'eama.models' has no attribute {name!r}")


def model_class(arch: str) -> type[nn.Module]:
    return get_model(arch)


def team_dims(team: str, env_or_specs: Any) -> dict[str, int]:
    """{obs_dim, act_dim, n_agents} of `team` from an EnvBase (its specs) or a mapping with those keys."""
    if isinstance(env_or_specs, Mapping):
        spec = env_or_specs.get(team, env_or_specs)
        missing = {"obs_dim", "act_dim", "n_agents"} - set(spec)
        if missing:
            raise ValueError(f"team dims for {team!r} miss {sorted(missing)}; got keys {sorted(spec)}")
        return {k: int(spec[k]) for k in ("obs_dim", "act_dim", "n_agents")}
    obs_spec = env_or_specs.full_observation_spec
    act_spec = env_or_specs.full_action_spec
    if team not in obs_spec.keys():
        raise ValueError(f"env has no team {team!r}; its observation spec holds {list(obs_spec.keys())}")
    obs_shape = obs_spec[team, "observation"].shape
    act_shape = act_spec[team, "action"].shape
    return {"obs_dim": int(obs_shape[-1]), "act_dim": int(act_shape[-1]), "n_agents": int(obs_shape[-2])}


def build_model(arch: str, model_kwargs: Mapping[str, Any]) -> nn.Module:
    """The team model from its full constructor kwargs (as stored in a checkpoint)."""
    return model_class(arch)(**dict(model_kwargs))


def full_model_kwargs(arch: str, model_kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """`model_kwargs` with the constructor's keyword defaults for what it leaves out: what a model stored
    before an option existed was built with (its kwargs lack the key), so it compares equal to today's."""
    import inspect

    defaults = {name: p.default for name, p in inspect.signature(model_class(arch)).parameters.items()
                if p.default is not inspect.Parameter.empty}
    return {**defaults, **dict(model_kwargs)}


@dataclass
class TeamPolicy:
    """A team's model and its TorchRL views (actor with get_dist, critic)."""

    arch: str
    team: str
    model: nn.Module
    model_kwargs: dict
    actor: nn.Module
    critic: nn.Module


def make_team_policy(arch: str, team: str, env_or_specs: Any, **kwargs) -> TeamPolicy:
    """Build a team policy sized from the env's specs; `kwargs` go to the model class.

    Example: make_team_policy("mat", "ants", env, d_model=64, n_heads=1, n_blocks=1, d_ff=256).
    """
    from eama.models.policy import team_modules

    cls = model_class(arch)
    model_kwargs = {**team_dims(team, env_or_specs), **kwargs}
    try:
        model = cls(**model_kwargs)
    except TypeError as err:
        raise TypeError(f"bad model options for arch {arch!r} ({cls.__name__}): {err}") from err
    return TeamPolicy(arch, team, model, model_kwargs, *team_modules(model, team))


__all__ = ["ARCHS", "TeamPolicy", "build_model", "full_model_kwargs", "get_model", "make_team_policy", "model_class", "model_spec",
           "register_model", "registered_models", "team_dims"]
