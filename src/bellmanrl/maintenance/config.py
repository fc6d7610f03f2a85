"""Configuration of the maintenance problem: frozen dataclasses, TOML presets, validation.

Every number of the problem lives in one :class:`MaintenanceConfig`, validated on
construction so a bad value fails with a :class:`~bellmanrl.errors.ConfigError` that names
the field (a negative shape, a zero scale, a repair table of the wrong size), never later
inside a simulation. Configs come from keyword arguments, a mapping, a TOML file or a
named preset (``"single"``, ``"multi"``) shipped in ``presets/``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from importlib import resources
from pathlib import Path
from typing import Any

from bellmanrl.errors import ConfigError
from bellmanrl.validation import need

__all__ = ["Component", "MaintenanceConfig", "load_config", "preset_names"]


@dataclass(frozen=True)
class Component:
    """One component of a machine and its Weibull failure law."""

    #: Weibull shape ``k`` (> 0; ``k > 1`` means the component wears out with age).
    shape: float
    #: Weibull scale ``lambda`` in steps (> 0): the age by which 63 % of components have failed.
    scale: float
    #: Name used in tables and labels.
    name: str = ""

    def __post_init__(self) -> None:
        for key in ("shape", "scale"):
            value = getattr(self, key)
            need(not isinstance(value, bool) and isinstance(value, (int, float)),
                 f"component {self.name or '?'}: Weibull {key} must be a number, got {value!r}")
            need(math.isfinite(value) and value > 0,
                 f"component {self.name or '?'}: Weibull {key} must be positive and finite, got {value}")
            object.__setattr__(self, key, float(value))


def _default_components() -> tuple[Component, ...]:
    return (Component(2.0, 4.0, "c1"), Component(2.0, 8.0, "c2"))


@dataclass(frozen=True)
class MaintenanceConfig:
    """The maintenance problem: machines, their components, technicians and the objective.

    All machines are identical: each carries every component of :attr:`components`.
    """

    #: Components of each machine, with their Weibull laws (default: scale 4 and 8, shape 2).
    components: tuple[Component, ...] = field(default_factory=_default_components)
    #: Planned-maintenance duration in steps, ``repair_times[t][c]`` for technician ``t``, component ``c``.
    repair_times: tuple[tuple[int, ...], ...] = ((2, 3),)
    #: Corrective-repair durations (same layout); ``None``: ``ceil(corrective_factor * repair_times)``.
    corrective_times: tuple[tuple[int, ...], ...] | None = None
    #: Factor by which a repair after a failure outlasts a planned maintenance (when not given per entry).
    corrective_factor: float = 2.0
    #: Number of machines sharing the technicians (1 for ``Maintenance-v0``).
    n_machines: int = 1
    #: Episode length in steps (a time limit: the episode is truncated, never terminated).
    horizon: int = 200
    #: Discount of the objective ``E[sum_t gamma^t r_t]`` the exact model is solved for and scored on.
    gamma: float = 0.95
    #: Reward of a step whose action was invalid (it then acts as "no action").
    invalid_reward: float = -2.0
    #: Survival probability below which ages are lumped into one capped age in the model.
    survival_eps: float = 1e-6

    def __post_init__(self) -> None:
        comps = self.components
        if isinstance(comps, Component):
            comps = (comps,)
        try:
            comps = tuple(c if isinstance(c, Component) else Component(**dict(c)) for c in comps)
        except TypeError as exc:
            raise ConfigError(f"components must be a list of {{shape, scale, name}} tables: {exc}") from None
        need(len(comps) > 0, "a machine needs at least one component")
        comps = tuple(c if c.name else replace(c, name=f"c{i + 1}") for i, c in enumerate(comps))
        need(len({c.name for c in comps}) == len(comps), f"component names must be unique, got {[c.name for c in comps]}")
        object.__setattr__(self, "components", comps)
        C = len(comps)
        object.__setattr__(self, "repair_times", _time_table(self.repair_times, "repair_times", C))
        T = len(self.repair_times)
        if self.corrective_times is not None:
            table = _time_table(self.corrective_times, "corrective_times", C)
            need(len(table) == T,
                 f"corrective_times has {len(table)} rows but repair_times has {T} (one row per technician)")
            object.__setattr__(self, "corrective_times", table)
        _check_number(self.corrective_factor, "corrective_factor", low=1.0, low_open=False)
        _check_int(self.n_machines, "n_machines", 1)
        _check_int(self.horizon, "horizon", 1)
        _check_number(self.gamma, "gamma", low=0.0, high=1.0, low_open=True, high_open=True)
        _check_number(self.invalid_reward, "invalid_reward")
        _check_number(self.survival_eps, "survival_eps", low=0.0, high=0.5, low_open=True, high_open=True)
        for key in ("corrective_factor", "gamma", "invalid_reward", "survival_eps"):
            object.__setattr__(self, key, float(getattr(self, key)))

    # ------------------------------------------------------------------ derived views
    @property
    def n_components(self) -> int:
        """Components per machine ``C``."""
        return len(self.components)

    @property
    def n_technicians(self) -> int:
        """Technicians ``T`` (rows of the repair table)."""
        return len(self.repair_times)

    @property
    def n_actions(self) -> int:
        """Actions of one machine: 0 is "no action", ``1 + t * C + c`` sends technician ``t`` to component ``c``."""
        return 1 + self.n_technicians * self.n_components

    @property
    def corrective(self) -> tuple[tuple[int, ...], ...]:
        """Corrective-repair durations ``[t][c]`` (given, or the planned ones times the factor, rounded up)."""
        if self.corrective_times is not None:
            return self.corrective_times
        return tuple(tuple(int(math.ceil(self.corrective_factor * d - 1e-9)) for d in row) for row in self.repair_times)

    def action(self, technician: int, component: int) -> int:
        """The action index that sends ``technician`` to ``component``."""
        return 1 + technician * self.n_components + component

    def decode_action(self, a: int) -> tuple[int, int] | None:
        """``(technician, component)`` of action ``a``, or ``None`` for "no action"."""
        if a == 0:
            return None
        return divmod(int(a) - 1, self.n_components)

    def to_dict(self) -> dict[str, Any]:
        """A plain mapping (TOML-ready) that :func:`load_config` reads back."""
        out: dict[str, Any] = {
            "n_machines": self.n_machines,
            "horizon": self.horizon,
            "gamma": self.gamma,
            "invalid_reward": self.invalid_reward,
            "survival_eps": self.survival_eps,
            "corrective_factor": self.corrective_factor,
            "repair_times": [list(r) for r in self.repair_times],
            "components": [{"name": c.name, "shape": c.shape, "scale": c.scale} for c in self.components],
        }
        if self.corrective_times is not None:
            out["corrective_times"] = [list(r) for r in self.corrective_times]
        return out

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], *, where: str = "config") -> "MaintenanceConfig":
        """Build from a mapping (a parsed TOML file or keyword arguments).

        Besides the field names, ``shapes``, ``scales`` and ``names`` (lists, one entry per
        component) set the components, which is handy on the command line
        (``--env-kwarg scales=[4,8]``). Unknown keys raise :class:`ConfigError`.
        """
        data = dict(data)
        names = {f.name for f in fields(cls)}
        shapes, scales, cnames = data.pop("shapes", None), data.pop("scales", None), data.pop("names", None)
        unknown = sorted(set(data) - names)
        need(not unknown, f"{where}: unknown key(s) {', '.join(map(repr, unknown))}; "
                          f"known: {', '.join(sorted(names | {'shapes', 'scales', 'names'}))}")
        if shapes is not None or scales is not None or cnames is not None:
            given = {k: v for k, v in (("shape", shapes), ("scale", scales), ("name", cnames)) if v is not None}
            for key, values in given.items():
                need(isinstance(values, Sequence) and not isinstance(values, str),
                     f"{where}: {key}s must be a list with one entry per component, got {values!r}")
            sizes = {len(v) for v in given.values()}
            need(len(sizes) == 1, f"{where}: {', '.join(k + 's' for k in given)} must have the same length, got "
                                  f"{', '.join(str(len(v)) for v in given.values())}")
            n = sizes.pop()
            base = data.get("components") or _default_components()
            base = [dict(c) if isinstance(c, Mapping) else {"shape": c.shape, "scale": c.scale, "name": c.name} for c in base]
            if len(base) != n:  # a new number of components: nothing to inherit from the old ones
                missing = [k for k in ("shape", "scale") if k not in given]
                need(not missing, f"{where}: {n} components need both shapes and scales (missing {missing[0] if missing else ''}s)")
                base = [{"name": ""} for _ in range(n)]
            for key, values in given.items():
                base = [dict(b, **{key: v}) for b, v in zip(base, values)]
            data["components"] = base
        if "components" in data:
            comps = data["components"]
            need(isinstance(comps, Sequence) and not isinstance(comps, (str, Mapping)),
                 f"{where}: components must be a list of tables, got {comps!r}")
            data["components"] = tuple(comps)
        for key in ("repair_times", "corrective_times"):
            if data.get(key) is not None:
                data[key] = _as_table(data[key], key)
        return cls(**data)

    def with_overrides(self, **overrides: Any) -> "MaintenanceConfig":
        """A copy with some fields (or ``shapes``/``scales``/``names``) replaced, validated again."""
        if not overrides:
            return self
        base = self.to_dict()
        if any(k in overrides for k in ("shapes", "scales", "names")) and "components" not in overrides:
            base["components"] = [dict(c) for c in base["components"]]
        if "repair_times" in overrides and "corrective_times" not in overrides:
            base.pop("corrective_times", None)
        base.update(overrides)
        return MaintenanceConfig.from_mapping(base, where="keyword arguments")


def preset_names() -> list[str]:
    """Names of the shipped presets (``presets/*.toml``)."""
    folder = resources.files("bellmanrl.maintenance") / "presets"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def load_config(source: str | Path | Mapping[str, Any] | MaintenanceConfig | None = None, **overrides: Any) -> MaintenanceConfig:
    """A validated config from a preset name, a TOML path, a mapping or a config, plus overrides.

    ``None`` means the ``"single"`` preset (the defaults of ``Maintenance-v0``). A TOML file may
    hold its keys at the top level or under a ``[maintenance]`` table.
    """
    if isinstance(source, MaintenanceConfig):
        return source.with_overrides(**overrides)
    if source is None:
        source = "single"
    if isinstance(source, Mapping):
        return MaintenanceConfig.from_mapping(source).with_overrides(**overrides)
    text_source = str(source)
    if text_source in preset_names():
        folder = resources.files("bellmanrl.maintenance") / "presets"
        text, where = (folder / f"{text_source}.toml").read_text(encoding="utf-8"), f"preset {text_source!r}"
    else:
        path = Path(text_source)
        need(path.exists(), f"no maintenance preset or TOML file {text_source!r} (presets: {', '.join(preset_names())})")
        from bellmanrl.textfiles import read_text

        text, where = read_text(path, ConfigError), str(path)
    from bellmanrl.textfiles import parse_toml

    data = parse_toml(text, where, ConfigError)
    if "maintenance" in data and isinstance(data["maintenance"], Mapping):
        data = data["maintenance"]
    return MaintenanceConfig.from_mapping(data, where=where).with_overrides(**overrides)


# ---------------------------------------------------------------------- validation helpers
def _as_table(value: Any, key: str) -> tuple[tuple[Any, ...], ...]:
    need(isinstance(value, Sequence) and not isinstance(value, str),
         f"{key} must be a list of rows (one per technician), got {value!r}")
    rows = []
    for row in value:
        need(isinstance(row, Sequence) and not isinstance(row, str),
             f"{key} must be a list of rows (one per technician, one entry per component), got {value!r}")
        rows.append(tuple(row))
    return tuple(rows)


def _time_table(table: Any, key: str, n_components: int) -> tuple[tuple[int, ...], ...]:
    table = _as_table(table, key)
    need(len(table) > 0, f"{key} needs at least one technician (one row)")
    out = []
    for t, row in enumerate(table):
        need(len(row) == n_components,
             f"{key} row {t} (technician {t}) has {len(row)} entries, expected {n_components} (one per component)")
        for c, d in enumerate(row):
            need(not isinstance(d, bool) and isinstance(d, (int, float)) and math.isfinite(d) and d == int(d) and d >= 1,
                 f"{key}[{t}][{c}] must be a whole number of steps >= 1, got {d!r}")
        out.append(tuple(int(d) for d in row))
    return tuple(out)


def _check_int(value: Any, key: str, low: int) -> None:
    need(not isinstance(value, bool) and isinstance(value, int) and value >= low,
         f"{key} must be a whole number >= {low}, got {value!r}")


def _check_number(
    value: Any,
    key: str,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
) -> None:
    need(not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value),
         f"{key} must be a finite number, got {value!r}")
    need(low is None or not (value < low or (low_open and value == low)),
         f"{key} must be {'>' if low_open else '>='} {low}, got {value}")
    need(high is None or not (value > high or (high_open and value == high)),
         f"{key} must be {'<' if high_open else '<='} {high}, got {value}")
