"""Prediction from recorded episodes: first-visit MC, every-visit MC and TD(0) over a file.

Episodes file (JSON): a list of episodes, each a list of steps ``[state, reward]`` or
``[state, action, reward]``; the reward is the one received on *leaving* that state. States
(and actions) may be strings or integers. Every episode ends in a terminal state after its
last step (value 0), so nothing is bootstrapped past the end::

    [
      [["A", 0], ["B", 0], ["C", 1]],
      [["A", "right", 0], ["C", "right", 1]]
    ]

Errors name the episode and the step, both counted from 1, as a human reads the file.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bellmanrl.errors import ConfigError, ModelFileError
from bellmanrl.tabular.updates import discounted_returns, first_visit_flags, mc_update, td0_update

OFFLINE_ALGORITHMS = ("mc-first-visit", "mc-every-visit", "td0")

Step = tuple[Any, Any, float]  # (state, action or None, reward)


@dataclass
class OfflinePrediction:
    """V per state learned from recorded episodes."""

    algo: str
    gamma: float
    alpha: float | None
    V: dict[Any, float]
    visits: dict[Any, int]
    episodes: int
    steps: int
    sweeps: int = 1
    history: list[dict[Any, float]] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """JSON form: ``V`` and ``visits`` keyed by state (as strings, JSON's only key type)."""
        return {
            "algo": self.algo,
            "gamma": self.gamma,
            "alpha": self.alpha,
            "episodes": self.episodes,
            "steps": self.steps,
            "sweeps": self.sweeps,
            "V": {str(s): v for s, v in self.V.items()},
            "visits": {str(s): n for s, n in self.visits.items()},
        }


def _is_label(x: Any) -> bool:
    return (isinstance(x, str) or isinstance(x, int)) and not isinstance(x, bool)


def parse_episodes(data: Any, source: str = "episodes") -> list[list[Step]]:
    """Validate the decoded JSON of an episodes file; raise ModelFileError naming episode and step."""
    if not isinstance(data, list):
        raise ModelFileError(f"{source}: expected a list of episodes, got {type(data).__name__}")
    if not data:
        raise ModelFileError(f"{source}: the file holds no episodes")
    out: list[list[Step]] = []
    width = None
    for i, ep in enumerate(data, start=1):
        if not isinstance(ep, list) or not ep:
            raise ModelFileError(f"{source}: episode {i} must be a non-empty list of steps, got {json.dumps(ep)[:60]}")
        steps: list[Step] = []
        for j, step in enumerate(ep, start=1):
            where = f"{source}: episode {i}, step {j}"
            if not isinstance(step, list) or len(step) not in (2, 3):
                raise ModelFileError(f"{where}: a step is [state, reward] or [state, action, reward], got {json.dumps(step)[:60]}")
            if width is None:
                width = len(step)
            elif len(step) != width:
                raise ModelFileError(f"{where}: has {len(step)} entries but earlier steps have {width}")
            state, reward = step[0], step[-1]
            action = step[1] if len(step) == 3 else None
            if not _is_label(state):
                raise ModelFileError(f"{where}: state must be a string or an integer, got {json.dumps(state)}")
            if action is not None and not _is_label(action):
                raise ModelFileError(f"{where}: action must be a string or an integer, got {json.dumps(action)}")
            if isinstance(reward, bool) or not isinstance(reward, (int, float)) or not math.isfinite(reward):
                raise ModelFileError(f"{where}: reward must be a finite number, got {json.dumps(reward)}")
            steps.append((state, action, float(reward)))
        out.append(steps)
    return out


def load_episodes(path: str | Path) -> list[list[Step]]:
    """Read and validate an episodes file (JSON)."""
    from bellmanrl.textfiles import parse_json, read_text

    p = Path(path)
    return parse_episodes(parse_json(read_text(p), p), str(p))


def predict_offline(
    episodes: list[list[Step]],
    algo: str = "mc-first-visit",
    gamma: float = 1.0,
    alpha: float | None = None,
    sweeps: int = 1,
) -> OfflinePrediction:
    """Estimate V from recorded episodes.

    Parameters
    ----------
    episodes : list of episodes
        As returned by :func:`load_episodes`.
    algo : {"mc-first-visit", "mc-every-visit", "td0"}
    gamma : float
        Discount in [0, 1].
    alpha : float, optional
        Step size in (0, 1]. Monte Carlo without alpha averages the returns (alpha = 1/N(s));
        TD(0) without alpha uses 0.1.
    sweeps : int
        Passes over the episodes, in file order (more than one gives "batch" style estimates).
    """
    if algo not in OFFLINE_ALGORITHMS:
        from bellmanrl.errors import UnknownAlgorithmError

        raise UnknownAlgorithmError(f"unknown prediction algorithm {algo!r}; choose one of {', '.join(OFFLINE_ALGORITHMS)}")
    g = float(gamma)
    if not (0.0 <= g <= 1.0):
        raise ConfigError(f"gamma must lie in [0, 1], got {gamma}")
    if alpha is not None and not (0.0 < float(alpha) <= 1.0):
        raise ConfigError(f"alpha must lie in (0, 1], got {alpha}")
    if int(sweeps) < 1:
        raise ConfigError(f"sweeps must be at least 1, got {sweeps}")
    if algo == "td0" and alpha is None:
        alpha = 0.1
    V: dict[Any, float] = {}
    N: dict[Any, int] = {}
    history = []
    steps = 0
    for _ in range(int(sweeps)):
        for ep in episodes:
            states = [s for s, _, _ in ep]
            rewards = [r for _, _, r in ep]
            steps += len(ep)
            for s in states:
                V.setdefault(s, 0.0)
                N.setdefault(s, 0)
            if algo == "td0":
                for t, s in enumerate(states):
                    last = t == len(states) - 1
                    v_next = 0.0 if last else V[states[t + 1]]
                    N[s] += 1
                    V[s] = td0_update(V[s], rewards[t], 0.0 if last else g, v_next, float(alpha))
            else:
                returns = discounted_returns(rewards, g)
                flags = first_visit_flags(states) if algo == "mc-first-visit" else [True] * len(states)
                for s, G, use in zip(states, returns, flags):
                    if use:
                        N[s] += 1
                        V[s] = mc_update(V[s], G, float(alpha) if alpha is not None else 1.0 / N[s])
            history.append(dict(V))
    return OfflinePrediction(algo, g, None if alpha is None else float(alpha), V, N, len(episodes), steps,
                             int(sweeps), history)
