"""Search spaces: what ``bellmanrl tune`` may vary, read from TOML or taken from defaults.

A space file names one parameter per table (or per key, in short form)::

    # maintenance.toml
    [alpha]                      # a float range; log = true samples log-uniformly
    low = 0.01
    high = 1.0
    log = true

    [exploration]                # a categorical choice
    choices = ["epsilon-greedy", "boltzmann"]

    [temperature]                # only sampled when the condition holds
    low = 0.05
    high = 5.0
    log = true
    when = { exploration = "boltzmann" }

    episodes = 3000              # short forms: a scalar is fixed,
    gamma = [0.9, 0.999]         # two numbers are a range (ints give an int range),
    # schedule = ["linear", "exponential"]   # a list of strings is a choice

Every parameter becomes a keyword of the algorithm's config dataclass, which validates it;
a bad value therefore fails that trial (recorded as failed), not the study. Parameters are
suggested in file order, so a ``when`` condition may only refer to a parameter above it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bellmanrl.errors import ConfigError
from bellmanrl.validation import need

KINDS = ("float", "int", "categorical", "fixed")


@dataclass(frozen=True)
class Param:
    """One dimension of a search space."""

    name: str
    """Keyword of the algorithm's config this parameter sets."""
    kind: str
    """``"float"``, ``"int"``, ``"categorical"`` or ``"fixed"``."""
    low: float | None = None
    """Lower end of a range (inclusive)."""
    high: float | None = None
    """Upper end of a range (inclusive)."""
    log: bool = False
    """Sample a range log-uniformly (for step sizes and temperatures)."""
    step: float | None = None
    """Grid step of a range, if any."""
    choices: tuple = ()
    """Values of a categorical parameter."""
    value: Any = None
    """Value of a fixed parameter."""
    when: tuple[tuple[str, tuple], ...] = ()
    """Conditions ``(other, allowed values)``: the parameter is used only when all hold."""

    def __post_init__(self) -> None:
        where = f"search-space parameter {self.name!r}"
        need(self.kind in KINDS, f"{where}: type must be one of {', '.join(KINDS)}, got {self.kind!r}")
        if self.kind in ("float", "int"):
            need(self.low is not None and self.high is not None, f"{where}: a range needs low and high")
            need(math.isfinite(self.low) and math.isfinite(self.high) and self.low <= self.high,
                 f"{where}: need finite low <= high, got [{self.low}, {self.high}]")
            need(not self.log or self.low > 0, f"{where}: log = true needs low > 0, got {self.low}")
            need(not (self.log and self.step is not None), f"{where}: log and step cannot be combined")
            need(self.step is None or self.step > 0, f"{where}: step must be positive, got {self.step}")
        if self.kind == "categorical":
            need(len(self.choices) > 0, f"{where}: choices must not be empty")

    def active(self, chosen: Mapping[str, Any]) -> bool:
        """Whether every ``when`` condition holds for the values chosen so far."""
        return all(other in chosen and chosen[other] in allowed for other, allowed in self.when)

    def suggest(self, trial) -> Any:
        """Ask an Optuna trial for this parameter's value."""
        if self.kind == "fixed":
            return self.value
        if self.kind == "categorical":
            return trial.suggest_categorical(self.name, list(self.choices))
        if self.kind == "int":
            return trial.suggest_int(self.name, int(self.low), int(self.high), step=int(self.step or 1), log=self.log)
        return trial.suggest_float(self.name, float(self.low), float(self.high), step=self.step, log=self.log)

    def to_dict(self) -> dict[str, Any]:
        """The TOML table this parameter reads back from (for the resolved settings)."""
        if self.kind == "fixed":
            out: dict[str, Any] = {"value": self.value}
        elif self.kind == "categorical":
            out = {"choices": list(self.choices)}
        else:
            out = {"type": self.kind, "low": self.low, "high": self.high}
            if self.log:
                out["log"] = True
            if self.step is not None:
                out["step"] = self.step
        if self.when:
            out["when"] = {k: (list(v) if len(v) > 1 else v[0]) for k, v in self.when}
        return out


@dataclass(frozen=True)
class SearchSpace:
    """An ordered set of parameters; :meth:`suggest` turns a trial into config keywords."""

    params: tuple[Param, ...] = field(default_factory=tuple)
    source: str = "defaults"
    """Where the space came from (a file path or ``"defaults for ALGO"``)."""

    def __post_init__(self) -> None:
        seen: set[str] = set()
        for p in self.params:
            need(p.name not in seen, f"search space {self.source}: parameter {p.name!r} appears twice")
            for other, _ in p.when:
                need(other in seen,
                     f"search space {self.source}: {p.name!r} depends on {other!r}, which must be defined above it")
            seen.add(p.name)

    @property
    def names(self) -> list[str]:
        """Parameter names in order."""
        return [p.name for p in self.params]

    def suggest(self, trial) -> dict[str, Any]:
        """Keyword arguments for one trial: fixed values plus the trial's suggestions."""
        chosen: dict[str, Any] = {}
        for p in self.params:
            if p.active(chosen):
                chosen[p.name] = p.suggest(trial)
        return chosen

    def fixed(self) -> dict[str, Any]:
        """The fixed (not searched) parameters."""
        return {p.name: p.value for p in self.params if p.kind == "fixed"}

    def to_dict(self) -> dict[str, Any]:
        """A dict that :func:`space_from_dict` reads back (and ``tomli_w`` can write)."""
        return {p.name: p.to_dict() for p in self.params}

    def without(self, names: Iterable[str]) -> "SearchSpace":
        """The space minus some parameters (e.g. ones a command-line flag fixes)."""
        drop = set(names)
        return SearchSpace(tuple(p for p in self.params if p.name not in drop), self.source)


def _param_from(name: str, spec: Any, source: str) -> Param:
    where = f"search space {source}, parameter {name!r}"
    if isinstance(spec, Mapping):
        spec = dict(spec)
        when_raw = spec.pop("when", {})
        need(isinstance(when_raw, Mapping), f"{where}: when must be a table like {{ exploration = \"boltzmann\" }}")
        when = tuple((str(k), tuple(v) if isinstance(v, list) else (v,)) for k, v in when_raw.items())
        if "value" in spec:
            extra = set(spec) - {"value", "type"}
            need(not extra, f"{where}: a fixed value takes no {', '.join(sorted(extra))}")
            return Param(name, "fixed", value=spec["value"], when=when)
        if "choices" in spec:
            choices = spec.pop("choices")
            spec.pop("type", None)
            need(not spec, f"{where}: a choice takes no {', '.join(sorted(spec))}")
            need(isinstance(choices, list), f"{where}: choices must be a list")
            return Param(name, "categorical", choices=tuple(choices), when=when)
        allowed = {"type", "low", "high", "log", "step"}
        unknown = set(spec) - allowed
        need(not unknown, f"{where}: unknown key(s) {', '.join(sorted(unknown))} "
                          f"(allowed: {', '.join(sorted(allowed))}, choices, value, when)")
        need("low" in spec and "high" in spec, f"{where}: give low and high, choices, or value")
        low, high = spec["low"], spec["high"]
        for label, v in (("low", low), ("high", high)):
            need(not isinstance(v, bool) and isinstance(v, (int, float)), f"{where}: {label} must be a number, got {v!r}")
        kind = spec.get("type") or ("int" if isinstance(low, int) and isinstance(high, int) else "float")
        need(kind in ("float", "int"), f"{where}: a range has type float or int, got {kind!r}")
        return Param(name, kind, low=low, high=high, log=bool(spec.get("log", False)), step=spec.get("step"), when=when)
    if isinstance(spec, list):
        if len(spec) == 2 and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in spec):
            kind = "int" if all(isinstance(v, int) for v in spec) else "float"
            return Param(name, kind, low=spec[0], high=spec[1])
        need(len(spec) > 0, f"{where}: an empty list is neither a range nor a choice")
        return Param(name, "categorical", choices=tuple(spec))
    return Param(name, "fixed", value=spec)


def space_from_dict(data: Mapping[str, Any], source: str = "<dict>") -> SearchSpace:
    """Build a space from a mapping in the TOML file's shape (see the module docstring)."""
    need(isinstance(data, Mapping), f"search space {source}: expected a table of parameters")
    params = []
    for k, v in data.items():
        try:
            params.append(_param_from(str(k), v, source))
        except ConfigError as exc:
            text = str(exc)
            raise ConfigError(text if text.startswith("search space") else f"search space {source}: {text}") from None
    return SearchSpace(tuple(params), source)


def load_space(path: str | Path) -> SearchSpace:
    """Read a search space from a TOML file; errors name the file and the parameter."""
    from bellmanrl.textfiles import parse_toml, read_text

    path = Path(path)
    data = parse_toml(read_text(path, ConfigError), f"search space {path}", ConfigError)
    if "params" in data and isinstance(data["params"], Mapping) and len(data) == 1:
        data = data["params"]  # also accept everything under one [params] table
    return space_from_dict(data, str(path))


#: Candidate default dimensions per algorithm family, in suggestion order. Only those that are
#: fields of the algorithm's config are used, so a family's config decides what is tunable.
TABULAR_DEFAULTS: dict[str, Any] = {
    "alpha": {"low": 0.01, "high": 1.0, "log": True},
    "gamma": {"low": 0.8, "high": 0.999},
    "exploration": {"choices": ["epsilon-greedy", "boltzmann", "ucb"]},
    "epsilon": {"low": 0.01, "high": 0.5, "when": {"exploration": "epsilon-greedy"}},
    "epsilon_schedule": {"choices": ["constant", "linear", "exponential"], "when": {"exploration": "epsilon-greedy"}},
    "epsilon_decay": {"low": 0.99, "high": 0.9999, "when": {"exploration": "epsilon-greedy", "epsilon_schedule": "exponential"}},
    "epsilon_min": {"low": 0.0, "high": 0.1, "when": {"exploration": "epsilon-greedy", "epsilon_schedule": ["linear", "exponential"]}},
    "temperature": {"low": 0.01, "high": 10.0, "log": True, "when": {"exploration": "boltzmann"}},
    "ucb_c": {"low": 0.1, "high": 5.0, "when": {"exploration": "ucb"}},
}

DEEP_DEFAULTS: dict[str, Any] = {
    "learning_rate": {"low": 1e-4, "high": 3e-3, "log": True},
    "gamma": {"low": 0.9, "high": 0.999},
    "batch_size": {"choices": [32, 64, 128]},
    "ent_coef": {"low": 1e-4, "high": 0.05, "log": True},
    "clip_range": {"low": 0.1, "high": 0.3},
    "gae_lambda": {"low": 0.8, "high": 0.99},
}


def default_space(algo: str, config_fields: Iterable[str], family: str = "tabular") -> SearchSpace:
    """The default space for an algorithm: the family's candidates that its config accepts.

    A ``when`` condition on a parameter the config lacks is dropped (the parameter then
    always applies), so e.g. an algorithm without an ``exploration`` choice still gets
    ``epsilon``.
    """
    fields_ = set(config_fields)
    table = TABULAR_DEFAULTS if family == "tabular" else DEEP_DEFAULTS
    kept: dict[str, Any] = {}
    for name, spec in table.items():
        if name not in fields_:
            continue
        spec = dict(spec)
        when = {k: v for k, v in spec.pop("when", {}).items() if k in kept}
        if when:
            spec["when"] = when
        kept[name] = spec
    need(bool(kept), f"no default search space for {algo!r}; pass --space FILE.toml")
    return space_from_dict(kept, f"defaults for {algo}")
