"""Prediction from recorded episodes: Monte Carlo, TD(0), n-step TD and TD(lambda) over a file, with
incremental or true batch updating.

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

import numpy as np

from bellmanrl.errors import ConfigError, ConvergenceError, ModelFileError
from bellmanrl.tabular.updates import (
    discounted_returns,
    first_visit_flags,
    lambda_returns,
    mc_update,
    move_toward,
    n_step_return,
    td0_update,
    trace_bump,
)

OFFLINE_ALGORITHMS = ("mc-first-visit", "mc-every-visit", "td0", "n-step-td", "td-lambda", "td-lambda-online")
#: Algorithms with true batch updating (their target is linear in V with fixed coefficients).
BATCH_ALGORITHMS = ("td0", "n-step-td", "mc-first-visit", "mc-every-visit")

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
    #: Passes over the episodes (batch updating: passes until convergence).
    sweeps: int = 1
    history: list[dict[Any, float]] = field(default_factory=list)
    #: True when V is the converged batch-updating answer.
    batch: bool = False

    def to_dict(self) -> dict[str, Any]:
        """JSON form: ``V`` and ``visits`` keyed by state (as strings, JSON's only key type)."""
        return {
            "algo": self.algo,
            "gamma": self.gamma,
            "alpha": self.alpha,
            "episodes": self.episodes,
            "steps": self.steps,
            "sweeps": self.sweeps,
            "batch": self.batch,
            "V": {str(s): v for s, v in self.V.items()},
            "visits": {str(s): n for s, n in self.visits.items()},
        }


def _is_label(x: Any) -> bool:
    return (isinstance(x, str) or isinstance(x, int)) and not isinstance(x, bool)


def parse_episodes(data: Any, source: str = "episodes") -> list[list[Step]]:
    """Validate the decoded JSON of an episodes file; raise ModelFileError naming episode and step."""
    if not isinstance(data, list):
        raise ModelFileError(f"{source}: expected a list of episodes, got {type(data).__name__}")
    return _collect_episodes(iter(data), source)


def _collect_episodes(episodes, source: str) -> list[list[Step]]:
    """The checked episodes of the iterable ``episodes`` (one decoded episode at a time).

    Labels are shared: every occurrence of a state or action string is the same object, so a
    long file costs about 100 bytes a step, whatever the length of its labels.
    """
    out: list[list[Step]] = []
    width: list[int] = []
    labels: dict[Any, Any] = {}
    for i, ep in enumerate(episodes, start=1):
        out.append(_parse_episode(i, ep, width, labels, source))
    if not out:
        raise ModelFileError(f"{source}: the file holds no episodes")
    return out


def _parse_episode(i: int, ep: Any, width: list[int], labels: dict[Any, Any], source: str) -> list[Step]:
    if not isinstance(ep, list) or not ep:
        raise ModelFileError(f"{source}: episode {i} must be a non-empty list of steps, got {_dump(ep)}")
    steps: list[Step] = []
    for j, step in enumerate(ep, start=1):
        where = f"{source}: episode {i}, step {j}"
        if not isinstance(step, list) or len(step) not in (2, 3):
            raise ModelFileError(f"{where}: a step is [state, reward] or [state, action, reward], got {_dump(step)}")
        if not width:
            width.append(len(step))
        elif len(step) != width[0]:
            raise ModelFileError(f"{where}: has {len(step)} entries but earlier steps have {width[0]}")
        state, reward = step[0], step[-1]
        action = step[1] if len(step) == 3 else None
        if not _is_label(state):
            raise ModelFileError(f"{where}: state must be a string or an integer, got {_dump(state)}")
        if action is not None and not _is_label(action):
            raise ModelFileError(f"{where}: action must be a string or an integer, got {_dump(action)}")
        if isinstance(reward, bool) or not isinstance(reward, (int, float)) or not math.isfinite(reward):
            raise ModelFileError(f"{where}: reward must be a finite number, got {_dump(reward)}")
        state = labels.setdefault(state, state)
        if action is not None:
            action = labels.setdefault(action, action)
        steps.append((state, action, float(reward)))
    return steps


def _dump(x: Any) -> str:
    """``x`` as JSON for a message, cut to 60 characters."""
    try:
        return json.dumps(x)[:60]
    except (RecursionError, ValueError):
        return "a value nested too deeply to show"


#: Peak bytes of reading an episodes file, per byte of the file (a step of ~16 bytes of JSON
#: becomes a ~100-byte tuple; measured on files of short and long labels).
EPISODE_BYTES_PER_FILE_BYTE = 8


def load_episodes(path: str | Path) -> list[list[Step]]:
    """Read and validate an episodes file (JSON), one episode at a time.

    The file is streamed (:func:`bellmanrl.jsonstream.iter_json_array`): its text and its
    decoded lists are never held whole, only the checked steps. The memory that takes is
    estimated from the file's size first, and a file too large for the available memory is
    refused with the estimate before anything is read.
    """
    from bellmanrl.jsonstream import iter_json_array
    from bellmanrl.resources import check_memory

    p = Path(path)
    if p.is_file():
        check_memory(EPISODE_BYTES_PER_FILE_BYTE * p.stat().st_size, f"{p}: reading its episodes")
    return _collect_episodes(iter_json_array(p, expected="a list of episodes"), str(p))


def _initial_value(v_init: float | dict, s: Any) -> float:
    if isinstance(v_init, dict):
        return float(v_init.get(s, v_init.get(str(s), 0.0)))
    return float(v_init)


def load_values(path: str | Path) -> dict[Any, float]:
    """Read a starting V table: a JSON object ``{state: value}`` (states as in the episodes file)."""
    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ModelFileError(f"{p}: not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})") from None
    if isinstance(data, dict) and "V" in data and isinstance(data["V"], dict):
        data = data["V"]  # the output of `bellmanrl predict --json` starts another run
    if not isinstance(data, dict):
        raise ModelFileError(f"{p}: expected a JSON object {{state: value}}, got {type(data).__name__}")
    out: dict[Any, float] = {}
    for k, v in data.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ModelFileError(f"{p}: the value of state {k!r} must be a finite number, got {json.dumps(v)}")
        out[k] = float(v)
    return out


def predict_offline(
    episodes: list[list[Step]],
    algo: str = "mc-first-visit",
    gamma: float = 1.0,
    alpha: float | None = None,
    sweeps: int = 1,
    *,
    v_init: float | dict = 0.0,
    n: int = 3,
    lam: float = 0.9,
    trace: str = "accumulating",
    batch: bool = False,
    tol: float = 1e-10,
    max_iterations: int = 100_000,
) -> OfflinePrediction:
    """Estimate V from recorded episodes.

    Parameters
    ----------
    episodes : list of episodes
        As returned by :func:`load_episodes`.
    algo : {"mc-first-visit", "mc-every-visit", "td0", "n-step-td", "td-lambda", "td-lambda-online"}
    gamma : float
        Discount in [0, 1].
    alpha : float, optional
        Step size in (0, 1]. Monte Carlo without alpha averages the returns (alpha = 1/N(s)); the
        TD methods without alpha use 0.1; batch updating without alpha uses ``1 / max_s N(s)``.
    sweeps : int
        Passes over the episodes, in file order, each updating as it goes (not batch updating).
    v_init : float or dict
        Starting values: one number for every state (the book's random walk starts at 0.5), or
        ``{state: value}`` (states not named start at 0).
    n : int
        Steps of ``n-step-td``.
    lam : float
        lambda of ``td-lambda`` (offline lambda-return) and ``td-lambda-online`` (traces).
    trace : {"accumulating", "replacing"}
        Eligibility traces of ``td-lambda-online``.
    batch : bool
        True batch updating (Sutton & Barto 6.3): sum the increments of every step of every
        episode under the current V, apply them together, repeat until the largest change is
        below ``tol``. Converges to the batch answer whatever ``alpha`` (if small enough):
        certainty-equivalence for TD(0), the average return for Monte Carlo. Supports td0,
        n-step-td, mc-first-visit and mc-every-visit.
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
    if isinstance(n, bool) or int(n) != n or int(n) < 1:
        raise ConfigError(f"n must be a positive integer, got {n}")
    if not (0.0 <= float(lam) <= 1.0):
        raise ConfigError(f"lambda must lie in [0, 1], got {lam}")
    if trace not in ("accumulating", "replacing"):
        raise ConfigError(f"trace must be 'accumulating' or 'replacing', got {trace!r}")
    if not isinstance(v_init, dict) and not math.isfinite(float(v_init)):
        raise ConfigError(f"v_init must be finite, got {v_init}")
    if batch:
        return _batch_prediction(episodes, algo, g, alpha, v_init, int(n), float(tol), int(max_iterations))
    if algo in ("td0", "n-step-td", "td-lambda", "td-lambda-online") and alpha is None:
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
                if s not in V:
                    V[s] = _initial_value(v_init, s)
                    N[s] = 0
            _update_episode(algo, states, rewards, V, N, g, alpha, int(n), float(lam), trace == "replacing")
            history.append(dict(V))
    return OfflinePrediction(algo, g, None if alpha is None else float(alpha), V, N, len(episodes), steps,
                             int(sweeps), history)


def _update_episode(algo, states, rewards, V, N, g, alpha, n, lam, replacing) -> None:
    """Apply one recorded episode's updates to V in place (the episode ends in a terminal state)."""
    T = len(states)
    if algo == "td0":
        for t, s in enumerate(states):
            last = t == T - 1
            N[s] += 1
            V[s] = td0_update(V[s], rewards[t], 0.0 if last else g, 0.0 if last else V[states[t + 1]], float(alpha))
    elif algo == "n-step-td":
        for tau, s in enumerate(states):  # tau's update happens after step tau + n - 1, in tau order
            stop = min(tau + n, T)
            boot = V[states[stop]] if stop < T else 0.0
            N[s] += 1
            V[s] = move_toward(V[s], n_step_return(rewards, tau, stop, g, boot), float(alpha))
    elif algo == "td-lambda":
        targets = lambda_returns(rewards, [V[x] for x in states[1:]] + [0.0], g, lam, 0.0)
        for s, G in zip(states, targets):
            N[s] += 1
            V[s] = move_toward(V[s], G, float(alpha))
    elif algo == "td-lambda-online":
        E: dict[Any, float] = {}
        for t, s in enumerate(states):
            last = t == T - 1
            delta = rewards[t] + (0.0 if last else g * V[states[t + 1]]) - V[s]
            N[s] += 1
            E[s] = trace_bump(E.get(s, 0.0), replacing)
            for x in E:
                V[x] += float(alpha) * delta * E[x]
                E[x] *= g * lam
    else:
        returns = discounted_returns(rewards, g)
        flags = first_visit_flags(states) if algo == "mc-first-visit" else [True] * T
        for s, G, use in zip(states, returns, flags):
            if use:
                N[s] += 1
                V[s] = mc_update(V[s], G, float(alpha) if alpha is not None else 1.0 / N[s])


def batch_targets(episodes: list[list[Step]], algo: str, gamma: float, n: int, index: dict[Any, int]):
    """Every update of a batch as ``target = fixed + discount * V[boot]``: arrays ``(state, fixed, discount,
    boot)`` with ``boot = -1`` where nothing is bootstrapped. TD(0) is n = 1, Monte Carlo n = infinity."""
    rows: list[tuple[int, float, float, int]] = []
    for ep in episodes:
        states = [s for s, _, _ in ep]
        rewards = [r for _, _, r in ep]
        T = len(states)
        m = 1 if algo == "td0" else n if algo == "n-step-td" else T
        flags = first_visit_flags(states) if algo == "mc-first-visit" else [True] * T
        for tau in range(T):
            if not flags[tau]:
                continue
            stop = min(tau + m, T)
            fixed = n_step_return(rewards, tau, stop, gamma, 0.0)
            boot = index[states[stop]] if stop < T else -1
            rows.append((index[states[tau]], fixed, gamma ** (stop - tau) if boot >= 0 else 0.0, boot))
    arr = np.array(rows, dtype=np.float64).reshape(-1, 4)
    return arr[:, 0].astype(np.int64), arr[:, 1], arr[:, 2], arr[:, 3].astype(np.int64)


def _batch_prediction(episodes, algo, gamma, alpha, v_init, n, tol, max_iterations) -> OfflinePrediction:
    if algo not in BATCH_ALGORITHMS:
        raise ConfigError(f"batch updating supports {', '.join(BATCH_ALGORITHMS)}, not {algo}")
    labels: list[Any] = []
    index: dict[Any, int] = {}
    for ep in episodes:
        for s, _, _ in ep:
            if s not in index:
                index[s] = len(labels)
                labels.append(s)
    st, fixed, disc, boot = batch_targets(episodes, algo, gamma, n, index)
    counts = np.bincount(st, minlength=len(labels))
    step = float(alpha) if alpha is not None else 1.0 / counts.max()
    V = np.array([_initial_value(v_init, s) for s in labels] + [0.0])  # last entry: "no bootstrap"
    for it in range(1, int(max_iterations) + 1):
        inc = step * np.bincount(st, weights=fixed + disc * V[boot] - V[st], minlength=len(labels))
        V[:-1] += inc
        change = float(np.max(np.abs(inc))) if inc.size else 0.0
        if not math.isfinite(change):
            break
        if change < tol:
            return OfflinePrediction(algo, gamma, step, {s: float(V[i]) for i, s in enumerate(labels)},
                                     {s: int(counts[i]) for i, s in enumerate(labels)}, len(episodes),
                                     int(sum(len(e) for e in episodes)), it, [], batch=True)
    what = f"diverged after {it} passes" if not math.isfinite(change) else \
        f"did not converge in {max_iterations} passes (last change {change:.3g})"
    raise ConvergenceError(
        f"batch {algo} {what}; alpha {step:g} may be too large for {int(counts.max())} visits of one state: "
        f"try alpha <= {1.0 / counts.max():.3g} (or leave --alpha out)"
    )
