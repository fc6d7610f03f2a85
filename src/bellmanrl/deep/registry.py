"""Deep-RL algorithms by name, their presets, and the protocol every algorithm follows.

The algorithm protocol
----------------------
Each algorithm is one module ``bellmanrl.deep.<algo>`` that reads top to bottom like a CleanRL
script and exposes exactly these names::

    NAME = "ppo"                       # the name users type: ``bellmanrl train ppo``

    @dataclass(frozen=True)
    class Config:
        '''One docstring line per field (attribute docstrings or a ``Attributes`` section).'''
        env_id: str = "CartPole-v1"    # required field name (the CLI sets it from --env)
        total_timesteps: int = 100_000 # required: environment steps summed over all envs
        seed: int = 0                  # required: the one seed everything is derived from
        device: str = "cpu"            # required: "cpu" or "cuda" (the CLI's --device)
        n_envs: int = 8
        ...
        def __post_init__(self):       # validate; raise bellmanrl.errors.ConfigError
            ...

    def train(config: Config, run: Run | None = None, *, resume_state: dict | None = None,
              progress: bool = False, env_fn: Callable | None = None) -> TrainResult: ...

    def make_policy(checkpoint_state: dict, config: Config
                    ) -> Callable[[np.ndarray, bool], np.ndarray]: ...

Rules for ``train`` (see :mod:`bellmanrl.deep.run` for the helpers):

* ``run`` is a :class:`~bellmanrl.deep.run.Run`; when ``None`` use ``Run(None)`` (in memory,
  no files). Call ``run.start(total_timesteps, progress=progress)`` once, then
  ``run.log_episode(step, ret, length)`` for each finished episode (``step`` = global env
  steps so far), ``run.log_scalars(step, {"loss": ..., ...})`` for training statistics,
  ``run.check_finite(step, loss_value)`` after each update (it sets ``run.should_stop`` and a
  message on NaN/inf), ``run.maybe_checkpoint(step, state_fn)`` once per loop iteration
  (``state_fn() -> dict`` is only called when a checkpoint is due), stop when
  ``run.should_stop`` is true, and end with ``return run.finish(step, state_fn)``, which writes
  the final checkpoint (unless the run stopped on NaN: then the last good one is kept) and
  returns the :class:`~bellmanrl.deep.run.TrainResult`.
* ``state_fn()`` returns only tensors and plain Python types (int, float, str, bool, lists,
  dicts, ``None``) so that checkpoints load with ``torch.load(..., weights_only=True)``. It must
  hold at least ``"model"`` (a ``state_dict``), ``"optimizer"``, ``"step"`` and the RNG states
  (:func:`bellmanrl.deep.run.capture_rng`). :meth:`Run.checkpoint` adds the run's own fields.
* ``resume_state`` is such a dict, loaded back; ``train`` restores from it and continues from
  ``resume_state["step"]``. Environments are re-seeded deterministically from
  ``(seed, step)``; the episodes in flight at checkpoint time are dropped (not logged), so the
  logs continue without duplicates or gaps.
* Threads: call :func:`bellmanrl.deep.run.set_torch_threads` (the Config's ``torch_threads``
  when it has one) before building networks; on CPU the same seed and config must give
  identical episode returns.
* Time limits: a *terminated* transition has discount 0, a *truncated* one bootstraps from the
  value of its real last observation (``info["final_obs"]`` with
  :func:`bellmanrl.deep.envs.make_vec_env`, which uses gymnasium's SAME_STEP autoreset).

Many seeds at once (optional)
----------------------------
An algorithm module MAY also expose::

    def train_seeds(configs: list[Config], runs: list[Run], *, resume_states: list[dict | None] | None = None,
                    progress: bool = False, env_fn: Callable | None = None) -> list[TrainResult]: ...

``configs[i]`` is the full config of seed i (identical except ``seed``), ``runs[i]`` its own
:class:`~bellmanrl.deep.run.Run` (its own run folder ``RUN_DIR/seed-S/``, logs and checkpoints
exactly as a single run writes them), ``resume_states[i]`` its checkpoint to continue from or
None. Each seed keeps its own networks, optimizer state, replay or rollout, exploration
schedule, random streams and environments; only arithmetic is batched (stacked parameters
``[K, ...]``, ``torch.bmm`` / ``baddbmm``). A seed whose loss goes non-finite stops alone (its
``run.check_finite`` -> its run finishes keeping its last good checkpoint) and the others go on.
Modules without ``train_seeds`` are trained by a loop over ``train``;
:func:`bellmanrl.deep.seeds.train_many` picks one or the other and spreads seeds over worker
processes.

``make_policy`` rebuilds the acting network from ``checkpoint_state`` and returns
``act(obs_batch, deterministic) -> actions`` (NumPy in, NumPy out), used by ``bellmanrl
evaluate``, ``bellmanrl record`` and the Python agents (:mod:`bellmanrl.agents`).

Presets
-------
``bellmanrl/deep/presets/<NAME>.toml`` holds tables ``[zoo."CartPole-v1"]`` (rl-baselines3-zoo's
hyperparameters, translated to our Config field names) and ``[tuned."CartPole-v1"]`` (ours).
With no ``--preset`` the tuned table is used when there is one for that environment.
``presets/atari.toml`` holds one table per algorithm and kind for every ``ALE/`` game
(rl-baselines3-zoo's ``atari`` entry; :func:`atari_presets`).
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import sys
import tomllib
import types
import typing
import warnings
from importlib import resources
from pathlib import Path
from typing import Any

from bellmanrl.errors import ConfigError, UnknownAlgorithmError, unknown_fields_error

#: Algorithm name -> module path (imported lazily: torch loads only when asked).
ALGORITHMS: dict[str, str] = {
    "dqn": "bellmanrl.deep.dqn",
    "c51": "bellmanrl.deep.c51",
    "qrdqn": "bellmanrl.deep.qrdqn",
    "rainbow": "bellmanrl.deep.rainbow",
    "reinforce": "bellmanrl.deep.reinforce",
    "actor-critic": "bellmanrl.deep.actor_critic",
    "a2c": "bellmanrl.deep.a2c",
    "ppo": "bellmanrl.deep.ppo",
}

PRESET_KINDS = ("zoo", "tuned")


def algorithm_names() -> list[str]:
    """Registered algorithm names, in registry order."""
    return list(ALGORITHMS)


def get_algorithm(name: str) -> types.ModuleType:
    """Import and return the module of algorithm ``name``.

    Raises
    ------
    UnknownAlgorithmError
        When no algorithm has that name, or its module is not written yet.
    """
    key = name.strip().lower().replace("_", "-")
    if key not in ALGORITHMS:
        raise UnknownAlgorithmError(f"unknown algorithm {name!r}; known: {', '.join(ALGORITHMS)}")
    try:
        module = importlib.import_module(ALGORITHMS[key])
    except ModuleNotFoundError as exc:
        if exc.name == ALGORITHMS[key]:
            raise UnknownAlgorithmError(f"algorithm {key!r} is registered but not available in this build") from exc
        raise
    for attr in ("NAME", "Config", "train", "make_policy"):
        if not hasattr(module, attr):
            raise UnknownAlgorithmError(f"algorithm module {ALGORITHMS[key]} lacks {attr!r}")
    return module


# --------------------------------------------------------------------------- presets


def load_presets(algo: str) -> dict[str, dict[str, dict[str, Any]]]:
    """The preset file of ``algo`` as ``{"zoo": {env_id: {...}}, "tuned": {...}}`` (empty if none)."""
    fname = f"{algo.replace('-', '_')}.toml"
    try:
        text = resources.files("bellmanrl.deep").joinpath("presets", fname).read_text(encoding="utf-8")
    except (FileNotFoundError, OSError):
        return {}
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"preset file {fname} is not valid TOML: {exc}") from exc
    return {kind: dict(data.get(kind, {})) for kind in PRESET_KINDS}


@functools.lru_cache(maxsize=1)
def _atari_tables() -> dict[str, Any]:
    text = resources.files("bellmanrl.deep").joinpath("presets", "atari.toml").read_text(encoding="utf-8")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"preset file atari.toml is not valid TOML: {exc}") from exc


def atari_presets(algo: str) -> dict[str, dict[str, Any]]:
    """``algo``'s tables in ``presets/atari.toml`` as ``{"zoo": {...}}``: one table per kind,
    used for every ``ALE/`` game (rl-baselines3-zoo's ``atari`` entry)."""
    return {kind: dict(table) for kind, table in _atari_tables().get(algo.replace("-", "_"), {}).items()}


def preset_values(algo: str, env_id: str, preset: str | None) -> dict[str, Any]:
    """Hyperparameters of ``preset`` ("zoo", "tuned" or None = tuned if it exists) for ``env_id``."""
    from bellmanrl.envs.atari import is_atari_id

    presets = load_presets(algo)
    atari = atari_presets(algo)
    if is_atari_id(env_id) and env_id not in presets.get(preset or "tuned", {}):  # one table for every game
        if preset is None:
            return dict(atari.get("tuned", {}))
        if preset in atari:
            return dict(atari[preset])
    if preset is None:
        return dict(presets.get("tuned", {}).get(env_id, {}))
    if preset not in PRESET_KINDS:
        raise ConfigError(f"--preset must be one of {', '.join(PRESET_KINDS)}, got {preset!r}")
    table = presets.get(preset, {})
    if env_id not in table:
        have = ", ".join(sorted(table) + (["every ALE/ game"] if preset in atari else [])) or "none"
        raise ConfigError(f"no {preset} preset of {algo} for {env_id!r} (presets exist for: {have})")
    return dict(table[env_id])


# --------------------------------------------------------------------------- configs as data


def _coerce(name: str, value: Any, hint: Any) -> Any:
    """Coerce a TOML/CLI value to the annotated type of a Config field, or raise ConfigError."""
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        if isinstance(value, str) and value.lower() in {"none", "null"} and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(name, value, arg)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(errors[0] if errors else f"{name}: bad value {value!r}")
    if origin in (tuple, list):
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            value = [value]
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{name} must be a list, got {value!r}")
        inner = args[0] if args else Any
        items = [_coerce(name, v, inner) for v in value]
        return tuple(items) if origin is tuple else items
    if origin is dict or hint is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{name} must be a table (key = value pairs), got {value!r}")
        return dict(value)
    if hint is Any:
        return value
    if hint is bool:
        if isinstance(value, bool):
            return value
        raise ConfigError(f"{name} must be true or false, got {value!r}")
    if hint is int:
        if isinstance(value, bool):
            raise ConfigError(f"{name} must be an integer, got {value!r}")
        if isinstance(value, int):
            return value
        if isinstance(value, float) and value.is_integer():
            return int(value)
        raise ConfigError(f"{name} must be an integer, got {value!r}")
    if hint is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        raise ConfigError(f"{name} must be a number, got {value!r}")
    if hint is str:
        if isinstance(value, str):
            return value
        raise ConfigError(f"{name} must be a string, got {value!r}")
    return value


def config_from_dict(config_cls: type, values: dict[str, Any], base: Any = None) -> Any:
    """Build ``config_cls`` from plain data (TOML tables, ``--set`` pairs), checking names and types.

    ``base`` (an instance) supplies the values not given; otherwise the class defaults do.
    Unknown keys raise :class:`ConfigError` naming each with the closest known field. A key
    the config has renamed (its ``RENAMED_FIELDS``) is read under its new name, with a
    :class:`DeprecationWarning` naming both, so old config files and saved runs keep working.
    """
    hints = typing.get_type_hints(config_cls)
    fields = {f.name for f in dataclasses.fields(config_cls)}
    values = _renamed(config_cls, values)
    unknown = set(values) - fields
    if unknown:
        raise unknown_fields_error(unknown, fields, getattr(sys.modules.get(config_cls.__module__), "NAME",
                                                            config_cls.__module__))
    kwargs = dataclasses.asdict(base) if base is not None else {}
    kwargs = {k: (tuple(v) if isinstance(v, list) else v) for k, v in kwargs.items()}
    for key, value in values.items():
        kwargs[key] = _coerce(key, value, hints[key])
    try:
        return config_cls(**kwargs)
    except TypeError as exc:
        raise ConfigError(f"bad config: {exc}") from exc


def _renamed(config_cls: type, values: dict[str, Any]) -> dict[str, Any]:
    """``values`` with every old field name of ``config_cls.RENAMED_FIELDS`` replaced by the new one."""
    renamed = getattr(config_cls, "RENAMED_FIELDS", {})
    out: dict[str, Any] = {}
    for key, value in values.items():
        new = renamed.get(key)
        if new is None:
            out[key] = value
            continue
        if new in values:
            raise ConfigError(f"config field {key!r} is the old name of {new!r}; give only {new!r}")
        warnings.warn(f"config field {key!r} of {config_cls.__module__} is now called {new!r}; "
                      f"the old name will stop working in the next release", DeprecationWarning, stacklevel=3)
        out[new] = value
    return out


def config_to_dict(config: Any) -> dict[str, Any]:
    """A Config as plain data (tuples become lists), e.g. to save as TOML/JSON."""
    out = {}
    for f in dataclasses.fields(config):
        v = getattr(config, f.name)
        out[f.name] = list(v) if isinstance(v, tuple) else v
    return out


def read_config_file(path: str | Path) -> dict[str, Any]:
    """Read a TOML config file as data. A ``[config]`` table is used when present."""
    from bellmanrl.textfiles import parse_toml, read_text

    path = Path(path)
    data = parse_toml(read_text(path, ConfigError), path, ConfigError)
    config = data.get("config", data)
    if not isinstance(config, dict):
        raise ConfigError(f"{path}: [config] must be a table of config fields")
    return dict(config)


def resolve_config(algo: str, env_id: str | None = None, *, preset: str | None = None,
                   config_file: str | Path | None = None, overrides: dict[str, Any] | None = None):
    """The Config of ``algo``: defaults < preset < config file < explicit overrides.

    Returns ``(module, config)``.
    """
    module = get_algorithm(algo)
    file_values = read_config_file(config_file) if config_file else {}
    overrides = dict(overrides or {})
    env = overrides.get("env_id") or env_id or file_values.get("env_id") or _default_env(module)
    values: dict[str, Any] = {}
    values.update(preset_values(module.NAME, env, preset))
    values.update(file_values)
    values.update(overrides)
    values["env_id"] = env
    return module, config_from_dict(module.Config, values)


def _default_env(module: types.ModuleType) -> str:
    for f in dataclasses.fields(module.Config):
        if f.name == "env_id":
            return f.default
    raise ConfigError(f"{module.__name__}.Config has no env_id field")
