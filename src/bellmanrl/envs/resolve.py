"""The one door to environments: every family, command and the experiments layer builds here.

:func:`make` takes what a user names a problem by and returns a Gymnasium environment:

- a bellmanrl id (``"bellmanrl/FrozenLake-v0"``) or any id in Gymnasium's registry
  (``"Taxi-v4"``, ``"CartPole-v1"``);
- a ``"module:Env-vN"`` id, Gymnasium's own convention: ``module`` is imported first (it
  registers ``Env-vN``), as ``gymnasium.make`` does;
- an ale-py game (``"ALE/Pong-v5"``), registered when first asked for
  (:mod:`bellmanrl.envs.atari`; ``bellmanrl[atari]`` installs ale-py);
- any id registered by the modules named in ``gym_packages`` (rl-baselines3-zoo's
  ``--gym-packages``), imported before the id is looked up;
- a ``gymnasium.Env`` instance (returned as it is) or a zero-argument callable returning one.

Keyword arguments typed on the command line arrive as :class:`CliValue` strings and are
converted here, from the environment's signature (annotations first, then the type of the
default), so ``is_slippery=maybe`` is a one-line error instead of a truthy string.

:func:`model_of` is the one reader of "this environment carries an exact model": it returns
an :class:`EnvModel` (the :class:`~bellmanrl.mdp.TabularMDP`, the episode's time limit, and
whether the environment samples its steps from that model) or ``None``. An environment
exposes its model as ``unwrapped.mdp`` (and ``unwrapped.samples_model = False`` when it
simulates something else that the model describes exactly, as the Weibull maintenance
simulator does); a Gymnasium toy-text ``P`` table is converted by
:meth:`TabularMDP.from_gymnasium`.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import json
import math
import os
import sys
import types
import typing
import warnings
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

import gymnasium

from bellmanrl.envs.registry import ENV_SPECS, PARALLEL_ENVS, check_kwargs, unknown
from bellmanrl.errors import BellmanRLError, ConfigError, UnknownEnvironmentError

__all__ = [
    "ALIASES",
    "CliValue",
    "EnvModel",
    "EnvNote",
    "canonical_id",
    "coerce_kwargs",
    "import_gym_packages",
    "make",
    "make_mdp",
    "model_of",
    "resolve_id",
    "typed_kwargs",
]

#: Ids Gymnasium removed, and the id that replaced them (used with a one-line note).
ALIASES: dict[str, str] = {
    "LunarLander-v2": "LunarLander-v3",
    "LunarLanderContinuous-v2": "LunarLanderContinuous-v3",
    "BipedalWalker-v2": "BipedalWalker-v3",
    "CarRacing-v2": "CarRacing-v3",
    "Taxi-v3": "Taxi-v4",
    "CliffWalking-v0": "CliffWalking-v1",
}

#: Suffixes read as model files instead of ids.
MODEL_SUFFIXES = (".json", ".toml", ".npz")

#: Keywords ``gymnasium.make`` takes itself (not passed to the environment's constructor).
_MAKE_KEYWORDS = {"max_episode_steps": int, "disable_env_checker": bool, "render_mode": str}


class EnvNote(UserWarning):
    """A note for the user about how an id was resolved (the CLI prints it as one line)."""


class CliValue(str):
    """A keyword value typed on the command line: converted by :func:`coerce_kwargs` to the
    type the environment's signature asks for (plain ``str`` values from Python are kept)."""


# --------------------------------------------------------------------------- ids


def import_gym_packages(modules: Iterable[str] | None) -> None:
    """Import each module (it registers its environments with Gymnasium)."""
    for name in modules or ():
        name = str(name).strip()
        if not name:
            continue
        try:
            _import_from_here(name)
        except ImportError as exc:
            raise UnknownEnvironmentError(f"cannot import gym package {name!r}: {exc}") from exc
        except BellmanRLError:
            raise
        except Exception as exc:  # a user module that fails while registering
            raise ConfigError(f"importing gym package {name!r} failed: {type(exc).__name__}: {exc}") from exc


def _import_from_here(name: str) -> None:
    """Import ``name``; if it is not found, look in the working directory too, as ``python -m``
    would (the installed ``bellmanrl`` script does not put it on ``sys.path``)."""
    try:
        importlib.import_module(name)
    except ModuleNotFoundError as exc:
        here = os.getcwd()
        top = name.partition(".")[0]
        if exc.name not in (name, top) or here in sys.path or "" in sys.path:
            raise
        sys.path.append(here)
        try:
            importlib.import_module(name)
        except ImportError:
            sys.path.remove(here)
            raise


def resolve_id(env_id: str, gym_packages: Iterable[str] | None = None) -> str:
    """The registered id ``env_id`` names, after importing ``gym_packages`` and a ``module:`` prefix.

    Raises :class:`UnknownEnvironmentError` naming close matches when nothing has that id.
    """
    if not isinstance(env_id, str) or not env_id.strip():
        raise UnknownEnvironmentError(f"an environment id must be a non-empty string, got {env_id!r}")
    import_gym_packages(gym_packages)
    env_id = env_id.strip()
    if ":" in env_id:
        module, _, name = env_id.partition(":")
        import_gym_packages([module])
        env_id = name
    if env_id.startswith("ALE/"):  # ale-py's games register on first use (or say how to install it)
        from bellmanrl.envs.atari import register_ale

        register_ale()
    registry = gymnasium.envs.registration.registry
    if env_id not in registry and env_id in ALIASES and ALIASES[env_id] in registry:
        new = ALIASES[env_id]
        warnings.warn(f"{env_id} was removed from Gymnasium; using {new}", EnvNote, stacklevel=2)
        env_id = new
    if env_id not in registry:
        if env_id in PARALLEL_ENVS:
            raise ConfigError(f"{env_id} is a parallel (multi-agent) environment: build it with make_parallel({env_id!r})")
        raise unknown(env_id, list(registry), what="environment id")
    return env_id


# --------------------------------------------------------------------------- keyword types


def _entry_point(env_id: str) -> Callable[..., Any] | None:
    entry = gymnasium.envs.registration.registry[env_id].entry_point
    if isinstance(entry, str):
        try:
            entry = gymnasium.envs.registration.load_env_creator(entry)
        except Exception as exc:  # noqa: BLE001 - a broken entry point is the user's env
            raise UnknownEnvironmentError(f"environment {env_id!r} has an entry point that cannot be loaded: {exc}") from exc
    return entry


def _hints(func: Callable[..., Any]) -> dict[str, Any]:
    target = func.__init__ if inspect.isclass(func) else func
    try:
        return typing.get_type_hints(target)
    except Exception:  # noqa: BLE001 - unresolvable annotations: fall back to defaults
        return {}


def _parse_as(text: str, tp: Any, key: str, what: str) -> Any:
    """``text`` converted to type ``tp`` (a class, Optional/Union, Literal, list/tuple/dict)."""
    origin = typing.get_origin(tp)
    low = text.strip().lower()
    if tp is Any or tp is None or tp is inspect.Parameter.empty:
        return _json_or_text(text)
    if origin in (typing.Union, types.UnionType):
        members = typing.get_args(tp)
        if type(None) in members and low in {"none", "null"}:
            return None
        errors = []
        for m in members:
            if m is type(None):
                continue
            try:
                return _parse_as(text, m, key, what)
            except ConfigError as exc:
                errors.append(str(exc))
        if len(errors) == 1:  # Optional[X]: X's own message says what was wrong
            raise ConfigError(errors[0])
        names = " or ".join(getattr(m, "__name__", str(m)) for m in members if m is not type(None))
        raise ConfigError(f"{what}: {key}={text!r} is not a {names}")
    if origin is typing.Literal:
        for choice in typing.get_args(tp):
            if str(choice) == text or (isinstance(choice, bool) and low == str(choice).lower()):
                return choice
        raise ConfigError(f"{what}: {key}={text!r} is not one of {', '.join(map(repr, typing.get_args(tp)))}")
    base = origin or tp
    if base is bool:
        if low in {"true", "1", "yes", "on"}:
            return True
        if low in {"false", "0", "no", "off"}:
            return False
        raise ConfigError(f"{what}: {key}={text!r} is not a boolean (true or false)")
    if base is int:
        try:
            return int(text.strip())
        except ValueError:
            raise ConfigError(f"{what}: {key}={text!r} is not an integer") from None
    if base is float:
        try:
            value = float(text.strip())
        except ValueError:
            raise ConfigError(f"{what}: {key}={text!r} is not a number") from None
        if not math.isfinite(value):
            raise ConfigError(f"{what}: {key}={text!r} is not a finite number")
        return value
    if base is str:
        return str(text)
    if inspect.isclass(base) and issubclass(base, (list, tuple, dict, set, frozenset)) or base in (
            typing.Sequence, typing.Mapping) or (inspect.isclass(base) and base.__module__ == "collections.abc"):
        try:
            value = json.loads(text)
        except (json.JSONDecodeError, RecursionError):
            raise ConfigError(f"{what}: {key}={text!r} is not JSON (a list or table in JSON syntax)") from None
        if isinstance(value, dict):
            if inspect.isclass(base) and issubclass(base, (list, tuple, set, frozenset)):
                raise ConfigError(f"{what}: {key}={text!r} is a JSON object, expected a list")
            return value
        if isinstance(value, list):
            if inspect.isclass(base) and issubclass(base, dict):
                raise ConfigError(f"{what}: {key}={text!r} is a JSON list, expected an object")
            return tuple(value) if inspect.isclass(base) and issubclass(base, tuple) else value
        raise ConfigError(f"{what}: {key}={text!r} is not a JSON list or object")
    return _json_or_text(text)


def _json_or_text(text: str) -> Any:
    """Untyped keyword: JSON when it parses (numbers, booleans, lists), else the string itself."""
    try:
        return json.loads(text)
    except (json.JSONDecodeError, RecursionError):
        low = text.strip().lower()
        if low in {"true", "false"}:
            return low == "true"
        return str(text)


def coerce_kwargs(func: Callable[..., Any] | None, kwargs: Mapping[str, Any], what: str) -> dict[str, Any]:
    """Convert the :class:`CliValue` entries of ``kwargs`` to the types ``func``'s signature asks for.

    The type of a keyword comes from its annotation, else from its default's type (``None``
    defaults and ``**kwargs`` take JSON, else the text). Values that are not ``CliValue`` are
    left as they are (Python callers pass typed values).
    """
    out = dict(kwargs)
    if not any(isinstance(v, CliValue) for v in out.values()):
        return out
    params: Mapping[str, inspect.Parameter] = {}
    hints: dict[str, Any] = {}
    if func is not None:
        try:
            params = inspect.signature(func).parameters
        except (TypeError, ValueError):
            params = {}
        hints = _hints(func)
    for key, value in out.items():
        if not isinstance(value, CliValue):
            continue
        if key in _MAKE_KEYWORDS and key not in params:
            out[key] = _parse_as(str(value), _MAKE_KEYWORDS[key], key, what)
            continue
        tp: Any = hints.get(key, inspect.Parameter.empty)
        if tp is inspect.Parameter.empty and key in params:
            default = params[key].default
            if default is not inspect.Parameter.empty and default is not None:
                tp = type(default)
        out[key] = _parse_as(str(value), tp, key, what)
    return out


# --------------------------------------------------------------------------- make


def _is_env(obj: Any) -> bool:
    return hasattr(obj, "step") and hasattr(obj, "reset") and not inspect.isclass(obj)


def make(env: Any, *, gym_packages: Iterable[str] | None = None, **kwargs: Any) -> gymnasium.Env:
    """The environment ``env`` names (an id, a ``module:id``, an instance or a factory).

    Parameters
    ----------
    env : str, gymnasium.Env or callable
        What to build; see the module docstring.
    gym_packages : iterable of str, optional
        Modules imported first (they register environments).
    **kwargs
        The environment's keyword arguments, plus ``gymnasium.make``'s own
        (``max_episode_steps``, ``render_mode``, ``disable_env_checker``). ``render_mode`` is
        dropped for environments whose constructor does not take it (when it is ``None``) and
        refused in one line otherwise.

    Raises
    ------
    UnknownEnvironmentError
        No environment has that id (with close matches), or a module cannot be imported.
    ConfigError
        A keyword the environment does not take, a value of the wrong type, or an environment
        whose constructor fails.
    """
    if _is_env(env):
        if kwargs:
            raise ConfigError(f"an environment instance takes no keyword arguments; got {', '.join(kwargs)}")
        return env
    if callable(env) and not isinstance(env, str):
        if kwargs:
            raise ConfigError(f"an environment factory is called with no arguments; got {', '.join(kwargs)}")
        built = env()
        if not _is_env(built):
            raise ConfigError(f"the environment factory returned {type(built).__name__}, not an environment")
        return built
    env_id = resolve_id(env, gym_packages)
    gym_spec = gymnasium.envs.registration.registry[env_id]
    entry = _entry_point(env_id)
    kwargs = coerce_kwargs(entry, kwargs, env_id)
    env_kwargs = {k: v for k, v in kwargs.items() if k not in _MAKE_KEYWORDS}
    check_kwargs(entry, env_kwargs, env_id)
    if "render_mode" in kwargs and not _takes(entry, "render_mode"):
        if kwargs["render_mode"] is not None:
            raise ConfigError(f"environment {env_id!r} cannot render: its constructor takes no render_mode")
        kwargs.pop("render_mode")
    own = ENV_SPECS.get(env_id)
    if own is not None and own.steps_for is not None and "max_episode_steps" not in kwargs:
        model_kwargs = {**gym_spec.kwargs, **env_kwargs}
        model_kwargs.pop("render_mode", None)
        kwargs["max_episode_steps"] = own.steps_for(**model_kwargs)
    try:
        return gymnasium.make(env_id, **kwargs)
    except gymnasium.error.DependencyNotInstalled as exc:
        raise UnknownEnvironmentError(f"environment {env_id!r} needs a package that is not installed: {exc}") from exc
    except BellmanRLError:
        raise
    except Exception as exc:  # the environment's own constructor failed on these arguments
        raise ConfigError(f"building {env_id} failed: {type(exc).__name__}: {exc}") from exc


def typed_kwargs(env: str, kwargs: Mapping[str, Any], gym_packages: Iterable[str] | None = None) -> dict[str, Any]:
    """``kwargs`` with their :class:`CliValue` entries typed for ``env``'s constructor, and
    every keyword checked against it (for callers that store them, as deep configs do)."""
    env_id = resolve_id(env, gym_packages)
    entry = _entry_point(env_id)
    out = coerce_kwargs(entry, kwargs, env_id)
    check_kwargs(entry, {k: v for k, v in out.items() if k not in _MAKE_KEYWORDS}, env_id)
    return out


def canonical_id(env: str, gym_packages: Iterable[str] | None = None) -> str:
    """The id to store for ``env``: a removed id replaced by its successor, a ``module:``
    prefix kept (so the module is imported again when the run is evaluated)."""
    name = resolve_id(env, gym_packages)
    module = env.strip().partition(":")[0] if ":" in env else None
    return f"{module}:{name}" if module else name


def _takes(func: Callable[..., Any] | None, name: str) -> bool:
    if func is None:
        return True
    try:
        params = inspect.signature(func).parameters
    except (TypeError, ValueError):
        return True
    return name in params or any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())


# --------------------------------------------------------------------------- exact models


@dataclasses.dataclass(frozen=True)
class EnvModel:
    """The exact model an environment carries, with its time limit."""

    mdp: Any
    """The :class:`~bellmanrl.mdp.TabularMDP` (its discount is the problem's)."""
    horizon: int | None
    """The episode's time limit (``max_episode_steps``, else the environment's own
    ``episode_horizon``; ``None``: none)."""
    samples_model: bool = True
    """Whether the environment draws its steps from ``mdp`` (then a learner may sample from the
    model directly and get the same problem); ``False`` for a simulator that ``mdp`` describes."""


def model_of(env: Any) -> EnvModel | None:
    """The exact model of an environment instance, or ``None`` when it carries none.

    Reads ``env.unwrapped.mdp`` (with ``unwrapped.samples_model``, default ``True``), else a
    Gymnasium toy-text ``P`` table over ``Discrete`` spaces (undiscounted, from the env's own
    ``initial_state_distrib``). The result is cached on the environment.
    """
    from bellmanrl.mdp.model import TabularMDP

    base = getattr(env, "unwrapped", env)
    cached = getattr(base, "_bellmanrl_env_model", None)
    if isinstance(cached, EnvModel):
        mdp = cached.mdp
    else:
        mdp = getattr(base, "mdp", None)
        if not isinstance(mdp, TabularMDP):
            mdp = _toy_text_model(base)
    if mdp is None:
        return None
    spec = getattr(env, "spec", None)
    horizon = getattr(spec, "max_episode_steps", None) if spec is not None else None
    if horizon is None:
        own = getattr(base, "episode_horizon", None)
        horizon = int(own) if isinstance(own, int) and not isinstance(own, bool) else None
    out = EnvModel(mdp, horizon, bool(getattr(base, "samples_model", True)))
    try:
        base._bellmanrl_env_model = out
    except AttributeError:  # an environment that forbids new attributes: no cache
        pass
    return out


def _toy_text_model(base: Any):
    from gymnasium import spaces

    from bellmanrl.mdp.model import TabularMDP

    P = getattr(base, "P", None)
    if not isinstance(P, dict):
        return None
    obs, act = getattr(base, "observation_space", None), getattr(base, "action_space", None)
    if not (isinstance(obs, spaces.Discrete) and isinstance(act, spaces.Discrete)):
        return None
    kw: dict[str, Any] = {}
    isd = getattr(base, "initial_state_distrib", None)
    if isd is not None:
        kw["initial"] = isd
    spec = getattr(base, "spec", None)
    name = getattr(spec, "id", None) or type(base).__name__
    try:
        return TabularMDP.from_gymnasium(P, int(obs.n), int(act.n), 1.0, name=name, **kw)
    except BellmanRLError as exc:
        raise ConfigError(f"{name}'s P table is not a valid model: {exc}") from exc


def _is_file_name(name: str) -> bool:
    return str(name).lower().endswith(MODEL_SUFFIXES) or Path(str(name)).is_file()


def make_mdp(env: Any, *, gym_packages: Iterable[str] | None = None, **kwargs: Any):
    """The exact :class:`~bellmanrl.mdp.TabularMDP` of an environment, a model file or an id.

    ``env`` is a bellmanrl id (built by its model factory, no environment needed), any id
    :func:`make` resolves whose environment carries a model (Gymnasium's toy-text ``P``
    tables included), a model file (``.json``, ``.toml``, ``.npz``; see :mod:`bellmanrl.mdp.io`),
    or an environment instance. Every form takes ``gamma=`` to set the discount.
    """
    gamma = kwargs.pop("gamma", None)
    if isinstance(gamma, CliValue):
        gamma = _parse_as(str(gamma), float, "gamma", "model")
    if isinstance(env, str):
        own = ENV_SPECS.get(env)
        if own is not None and own.mdp_factory is not None:
            kwargs = coerce_kwargs(own.mdp_factory, kwargs, env)
            check_kwargs(own.mdp_factory, kwargs, env)
            mdp = own.mdp_factory(**kwargs)
            return mdp if gamma is None else mdp.with_gamma(gamma)
        if _is_file_name(env):
            from bellmanrl.mdp.io import load_model

            if kwargs:
                raise ConfigError(f"a model file takes no arguments but gamma; got {', '.join(kwargs)}")
            mdp = load_model(env)
            return mdp if gamma is None else mdp.with_gamma(gamma)
    instance = make(env, gym_packages=gym_packages, **kwargs)
    try:
        found = model_of(instance)
    finally:
        if instance is not env:
            instance.close()
    if found is None:
        name = env if isinstance(env, str) else type(getattr(instance, "unwrapped", instance)).__name__
        raise ConfigError(f"{name} has no exact tabular model (no .mdp and no toy-text P table)")
    return found.mdp if gamma is None else found.mdp.with_gamma(gamma)
