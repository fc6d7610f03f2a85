"""The configuration every tabular learner takes: one frozen dataclass, validated on construction.

Built directly (``TabularConfig(episodes=2000, alpha=0.1)``) or from a dict of
hyperparameters, e.g. an Optuna trial's (``TabularConfig.from_dict(params)``, which names an
unknown key instead of raising a bare ``TypeError``). Every value out of range raises
:class:`~bellmanrl.errors.ConfigError` with the field's name.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from bellmanrl.errors import ConfigError, unknown_fields_error
from bellmanrl.tabular.exploration import EXPLORATIONS, Exploration, make_exploration
from bellmanrl.tabular.schedules import (
    Constant,
    ExponentialDecay,
    InverseCount,
    LinearDecay,
    PolynomialCount,
    Schedule,
)
from bellmanrl.validation import Validated

ALPHA_SCHEDULES = ("constant", "1/n", "polynomial", "exponential", "linear")
DECAY_KINDS = ("constant", "linear", "exponential")

#: Time limit used on the fast path when neither the config nor the environment names one.
DEFAULT_MAX_STEPS = 1000


@dataclass(frozen=True)
class TabularConfig(Validated):
    """Hyperparameters of a tabular learning run (prediction or control)."""

    #: Number of episodes per seed.
    episodes: int = 1000
    #: Step size alpha in (0, 1]; the start value of a decaying learning-rate schedule.
    alpha: float = 0.1
    #: Learning-rate schedule: "constant", "1/n" (1/N(s,a): sample average), "polynomial"
    #: (alpha / N(s,a)^alpha_power), "exponential" (alpha * alpha_decay^episode, floor alpha_min),
    #: "linear" (alpha -> alpha_min over the run's episodes).
    alpha_schedule: str = "constant"
    #: Exponent of the "polynomial" learning rate; Robbins-Monro needs 0.5 < power <= 1.
    alpha_power: float = 0.8
    #: Per-episode factor of the "exponential" learning rate, in (0, 1].
    alpha_decay: float = 1.0
    #: Floor of a decaying learning rate.
    alpha_min: float = 0.0
    #: Discount in [0, 1]; None takes the model's gamma, or 0.99 for an environment without model.
    gamma: float | None = None
    #: Epsilon of epsilon-greedy (start value when decaying), in [0, 1].
    epsilon: float = 0.1
    #: "constant", "linear" or "exponential"; None picks "exponential" when epsilon_decay < 1.
    epsilon_schedule: str | None = None
    #: Factor per unit of the exponential epsilon decay, in (0, 1].
    epsilon_decay: float = 1.0
    #: Floor of a decaying epsilon (also the end value of the linear decay).
    epsilon_min: float = 0.0
    #: Units over which the linear decay reaches epsilon_min; 0 means the whole run.
    epsilon_decay_span: int = 0
    #: What epsilon's and the temperature's schedules count: "episode" or "step".
    decay_unit: str = "episode"
    #: Exploration strategy: "epsilon-greedy", "boltzmann" or "ucb".
    exploration: str = "epsilon-greedy"
    #: Boltzmann temperature (start value), > 0.
    temperature: float = 1.0
    #: Per-unit factor of the temperature's exponential decay, in (0, 1].
    temperature_decay: float = 1.0
    #: Floor of the temperature, > 0.
    temperature_min: float = 0.01
    #: UCB bonus weight c >= 0.
    ucb_c: float = 1.0
    #: Initial action values (optimistic initialization when above the achievable returns).
    q_init: float = 0.0
    #: Time limit per episode (truncation, which bootstraps); None uses the environment's own
    #: limit, or DEFAULT_MAX_STEPS on the fast path when the environment has none.
    max_steps: int | None = None
    #: Steps n of the n-step return (n-step SARSA; n = 1 is SARSA).
    n_step: int = 3
    #: Trace decay lambda in [0, 1] of SARSA(lambda).
    lambda_: float = 0.9
    #: Eligibility traces of SARSA(lambda): "accumulating" or "replacing".
    trace: str = "accumulating"
    #: Off-policy Monte Carlo's estimator: "weighted" or "ordinary" importance sampling.
    importance_sampling: str = "weighted"
    #: Dyna-Q, Dyna-Q+, prioritized sweeping: simulated updates from the learned model per real step.
    planning_steps: int = 5
    #: Dyna-Q+: exploration bonus kappa sqrt(tau) for a pair last tried tau steps ago.
    kappa: float = 1e-3
    #: Prioritized sweeping: queue a pair when its |TD error| exceeds theta.
    theta: float = 1e-4
    #: Generic path: restrict choices (and the max of targets) to ``info["action_mask"]``.
    use_action_mask: bool = False
    #: Base seed; seed k of a multi-seed run is ``seed + k``.
    seed: int = 0

    def __post_init__(self) -> None:
        need = self.need

        def num(name: str, value: Any, *, integer: bool = False) -> float:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                try:
                    value = float(value)
                except (TypeError, ValueError):
                    raise ConfigError(f"{name} must be a number, got {value!r}") from None
            need(math.isfinite(value), f"{name} must be finite, got {value}")
            if integer:
                need(value == int(value), f"{name} must be an integer, got {value}")
                object.__setattr__(self, name, int(value))
                return int(value)
            object.__setattr__(self, name, float(value))
            return float(value)

        need(num("episodes", self.episodes, integer=True) >= 1, f"episodes must be at least 1, got {self.episodes}")
        a = num("alpha", self.alpha)
        need(0.0 < a <= 1.0, f"alpha must lie in (0, 1], got {a}")
        need(self.alpha_schedule in ALPHA_SCHEDULES,
             f"alpha_schedule must be one of {', '.join(ALPHA_SCHEDULES)}, got {self.alpha_schedule!r}")
        need(0.0 < num("alpha_power", self.alpha_power) <= 1.0,
             f"alpha_power must lie in (0, 1], got {self.alpha_power}")
        need(0.0 < num("alpha_decay", self.alpha_decay) <= 1.0,
             f"alpha_decay must lie in (0, 1], got {self.alpha_decay}")
        need(0.0 <= num("alpha_min", self.alpha_min) <= 1.0, f"alpha_min must lie in [0, 1], got {self.alpha_min}")
        if self.gamma is not None:
            g = num("gamma", self.gamma)
            need(0.0 <= g <= 1.0, f"gamma must lie in [0, 1], got {g}")
        e = num("epsilon", self.epsilon)
        need(e >= 0.0, f"epsilon must be non-negative, got {e}")
        need(e <= 1.0, f"epsilon is a probability and must be at most 1, got {e}")
        need(0.0 < num("epsilon_decay", self.epsilon_decay) <= 1.0,
             f"epsilon_decay must lie in (0, 1], got {self.epsilon_decay}")
        need(0.0 <= num("epsilon_min", self.epsilon_min) <= 1.0,
             f"epsilon_min must lie in [0, 1], got {self.epsilon_min}")
        need(num("epsilon_decay_span", self.epsilon_decay_span, integer=True) >= 0,
             f"epsilon_decay_span must be non-negative, got {self.epsilon_decay_span}")
        need(self.epsilon_schedule is None or self.epsilon_schedule in DECAY_KINDS,
             f"epsilon_schedule must be one of {', '.join(DECAY_KINDS)}, got {self.epsilon_schedule!r}")
        need(self.decay_unit in ("episode", "step"), f"decay_unit must be 'episode' or 'step', got {self.decay_unit!r}")
        need(self.exploration in EXPLORATIONS,
             f"exploration must be one of {', '.join(EXPLORATIONS)}, got {self.exploration!r}")
        need(num("temperature", self.temperature) > 0.0, f"temperature must be positive, got {self.temperature}")
        need(0.0 < num("temperature_decay", self.temperature_decay) <= 1.0,
             f"temperature_decay must lie in (0, 1], got {self.temperature_decay}")
        need(num("temperature_min", self.temperature_min) > 0.0,
             f"temperature_min must be positive, got {self.temperature_min}")
        need(num("ucb_c", self.ucb_c) >= 0.0, f"ucb_c must be non-negative, got {self.ucb_c}")
        num("q_init", self.q_init)
        need(self.max_steps is None or num("max_steps", self.max_steps, integer=True) >= 1,
             f"max_steps must be at least 1, got {self.max_steps}")
        need(num("n_step", self.n_step, integer=True) >= 1, f"n_step must be at least 1, got {self.n_step}")
        need(0.0 <= num("lambda_", self.lambda_) <= 1.0, f"lambda_ must lie in [0, 1], got {self.lambda_}")
        need(self.trace in ("accumulating", "replacing"),
             f"trace must be 'accumulating' or 'replacing', got {self.trace!r}")
        need(self.importance_sampling in ("weighted", "ordinary"),
             f"importance_sampling must be 'weighted' or 'ordinary', got {self.importance_sampling!r}")
        need(num("planning_steps", self.planning_steps, integer=True) >= 0,
             f"planning_steps must be non-negative, got {self.planning_steps}")
        need(num("kappa", self.kappa) >= 0.0, f"kappa must be non-negative, got {self.kappa}")
        need(num("theta", self.theta) >= 0.0, f"theta must be non-negative, got {self.theta}")
        need(isinstance(self.use_action_mask, bool),
             f"use_action_mask must be true or false, got {self.use_action_mask!r}")
        num("seed", self.seed, integer=True)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_dict(cls, params: dict[str, Any]) -> "TabularConfig":
        """Build from a dict (e.g. Optuna's ``trial.params``); unknown keys raise ConfigError."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(params) - names
        if unknown:
            raise unknown_fields_error(unknown, names, "TabularConfig")
        return cls(**params)

    def replace(self, **changes: Any) -> "TabularConfig":
        """A copy with some fields changed (validated again)."""
        return TabularConfig.from_dict({**dataclasses.asdict(self), **changes})

    def to_dict(self) -> dict[str, Any]:
        """The fields as a plain dict (for JSON and run records)."""
        return dataclasses.asdict(self)

    # ------------------------------------------------------------------ derived objects
    def alpha_rate(self) -> Schedule:
        """The learning-rate schedule this config describes."""
        kind = self.alpha_schedule
        if kind == "constant":
            return Constant(value=self.alpha)
        if kind == "1/n":
            return InverseCount()
        if kind == "polynomial":
            return PolynomialCount(start=self.alpha, power=self.alpha_power)
        if kind == "exponential":
            return ExponentialDecay(start=self.alpha, factor=self.alpha_decay, floor=self.alpha_min)
        return LinearDecay(start=self.alpha, end=self.alpha_min, span=float(self.episodes))

    def epsilon_kind(self) -> str:
        """The epsilon schedule kind after resolving ``None``."""
        if self.epsilon_schedule is not None:
            return self.epsilon_schedule
        return "exponential" if self.epsilon_decay < 1.0 else "constant"

    def epsilon_rate(self) -> Schedule:
        """Epsilon's schedule."""
        kind = self.epsilon_kind()
        if kind == "constant":
            return Constant(unit=self.decay_unit, value=self.epsilon)
        if kind == "exponential":
            return ExponentialDecay(unit=self.decay_unit, start=self.epsilon, factor=self.epsilon_decay, floor=self.epsilon_min)
        span = self.epsilon_decay_span or (self.episodes if self.decay_unit == "episode" else self.episodes * 100)
        return LinearDecay(unit=self.decay_unit, start=self.epsilon, end=self.epsilon_min, span=float(span))

    def exploration_strategy(self) -> Exploration:
        """The exploration object (strategy plus its parameter schedule)."""
        if self.exploration == "epsilon-greedy":
            sched = self.epsilon_rate()
        elif self.exploration == "boltzmann":
            if self.temperature_decay < 1.0:
                sched = ExponentialDecay(
                    unit=self.decay_unit, start=self.temperature, factor=self.temperature_decay, floor=self.temperature_min
                )
            else:
                sched = Constant(unit=self.decay_unit, value=self.temperature)
        else:
            sched = Constant(unit=self.decay_unit, value=self.ucb_c)
        return make_exploration(self.exploration, sched)
