"""Model-based learning as the lectures describe it: learn the model from data, then solve it.

From transitions ``(s, a, r, s')`` the maximum-likelihood model is the table of counts,

    P_hat(s'|s,a) = N(s, a, s') / N(s, a),    R_hat(s, a, s') = mean of the rewards seen on (s, a, s'),

with ``N(s, a)`` the number of visits of each pair (kept: it says how much each row is worth).
A pair never tried gets a self-loop with reward 0 (it leads nowhere and pays nothing, so a
greedy planner is not lured by an invented reward); :attr:`ModelEstimate.unvisited` lists
them. The estimate is an ordinary :class:`~bellmanrl.mdp.TabularMDP`, so every planning
solver runs on it unchanged, and :func:`compare_on_true_model` says how the greedy policy of
the estimate does on the true model: its exact value there against ``V*``.

Data come from a generative model (:func:`sample_transitions`: ``n`` draws per pair from the
true model, one seeded generator) or from an episodes file (:func:`estimate_from_episodes`,
the format of :mod:`bellmanrl.tabular.offline`: steps ``[state, action, reward]``, the reward
received on leaving the state). An episode ends in a terminal state after its last step
without saying which, so the estimate from episodes has one more state, the terminal ``end``,
reached after every episode's last step.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from bellmanrl.resources import check_memory

from bellmanrl.errors import ConfigError, ImproperPolicyError, ModelFileError
from bellmanrl.mdp.model import TabularMDP

#: Label of the terminal state that ends every recorded episode in an estimate from episodes.
END_STATE = "end"


@dataclass(frozen=True)
class ModelEstimate:
    """A model estimated from data.

    Attributes
    ----------
    mdp : TabularMDP
        ``P_hat`` and ``R_hat`` (unvisited pairs: a self-loop with reward 0).
    counts : numpy.ndarray
        ``(S, A)`` visits ``N(s, a)``.
    n_transitions : int
        Transitions used.
    unvisited : numpy.ndarray
        ``(S, A)`` mask of the non-terminal pairs never seen.
    source : str
        Where the data came from, in words.
    """

    mdp: TabularMDP
    counts: np.ndarray
    n_transitions: int
    unvisited: np.ndarray
    source: str

    def summary(self) -> str:
        """One line: transitions, visits per pair, pairs never seen."""
        open_counts = self.counts[~self.mdp.terminal]
        lo = int(open_counts.min()) if open_counts.size else 0
        hi = int(open_counts.max()) if open_counts.size else 0
        return (f"model estimated from {self.n_transitions} transitions ({self.source}): visits per (s, a) "
                f"{lo}..{hi}, {int(self.unvisited.sum())} non-terminal pair(s) never tried")


def estimate_model(s: Any, a: Any, r: Any, s2: Any, template: TabularMDP, source: str = "transitions",
                   extra_terminal: str | None = None) -> ModelEstimate:
    """The count-based estimate from transition arrays, on the state and action space of ``template``.

    Parameters
    ----------
    s, a, r, s2 : array_like
        Equal-length arrays of states, actions, rewards and next states (indices).
    template : TabularMDP
        Gives the number of states and actions, labels, terminal states, initial
        distribution and discount of the estimate (its transitions are not used).
    extra_terminal : str, optional
        Add one terminal state with this label (index ``S``) for episode ends.
    """
    s, a, s2 = (np.asarray(x, dtype=np.int64).ravel() for x in (s, a, s2))
    r = np.asarray(r, dtype=np.float64).ravel()
    if not (s.size == a.size == r.size == s2.size):
        raise ConfigError(f"transition arrays differ in length: {s.size}, {a.size}, {r.size}, {s2.size}")
    S0, A = template.n_states, template.n_actions
    S = S0 + (1 if extra_terminal else 0)
    for name, x, n in (("state", s, S0), ("action", a, A), ("next state", s2, S)):
        if x.size and ((x < 0).any() or (x >= n).any()):
            raise ConfigError(f"{name} index {int(x[(x < 0) | (x >= n)][0])} is out of range 0..{n - 1}")
    terminal = np.zeros(S, dtype=bool)
    terminal[:S0] = template.terminal
    if extra_terminal:
        terminal[S0] = True
    visited_terminal = terminal[s]
    if visited_terminal.any():
        k = int(np.flatnonzero(visited_terminal)[0])
        raise ConfigError(f"transition {k + 1} leaves the terminal state {template.state_labels[s[k]]}")
    flat = (s * A + a) * S + s2
    n_sas = np.bincount(flat, minlength=S * A * S).reshape(S, A, S).astype(np.float64)
    r_sum = np.bincount(flat, weights=r, minlength=S * A * S).reshape(S, A, S)
    counts = n_sas.sum(axis=2)
    unvisited = (counts == 0) & ~terminal[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        P = np.where(counts[:, :, None] > 0, n_sas / counts[:, :, None], 0.0)
        R = np.where(n_sas > 0, r_sum / np.maximum(n_sas, 1.0), 0.0)
    ss, aa = np.nonzero(unvisited)
    P[ss, aa, ss] = 1.0  # never tried: stay, earn nothing
    labels = list(template.state_labels) + ([extra_terminal] if extra_terminal else [])
    initial = np.append(template.initial, 0.0) if extra_terminal else template.initial
    mdp = TabularMDP(P, R, template.gamma, terminal=terminal, initial=initial, state_labels=labels,
                     action_labels=template.action_labels, name=f"estimate of {template.name or 'the model'}",
                     layout=None if extra_terminal else template.layout)
    return ModelEstimate(mdp, counts, int(s.size), unvisited, source)


def sample_transitions(mdp: TabularMDP, per_pair: int, rng: np.random.Generator):
    """``per_pair`` draws of ``(s', r)`` from every non-terminal pair ``(s, a)`` of ``mdp`` (a generative model).

    Returns ``(s, a, r, s2)`` arrays, drawn with the one generator ``rng``.
    """
    if not isinstance(rng, np.random.Generator):
        raise ConfigError("sample_transitions needs an explicit numpy.random.Generator")
    if int(per_pair) < 1:
        raise ConfigError(f"samples per (s, a) must be >= 1, got {per_pair}")
    arr = mdp.sampling_arrays()
    A, n = mdp.n_actions, int(per_pair)
    rows = np.flatnonzero(np.repeat(~mdp.terminal, A))
    check_memory(48.0 * rows.size * n, f"{n} samples for each of {rows.size} (s, a) pairs")
    u = rng.random((rows.size, n))
    picks = np.empty((rows.size, n), dtype=np.int64)
    for i, row in enumerate(rows):  # one vectorised search per (s, a) row
        lo, hi = arr.indptr[row], arr.indptr[row + 1]
        picks[i] = lo + np.minimum(np.searchsorted(arr.cumprob[lo:hi], u[i], side="right"), hi - lo - 1)
    k = picks.ravel()
    rows_rep = np.repeat(rows, n)
    return rows_rep // A, rows_rep % A, arr.reward[k], arr.indices[k]


def estimate_from_samples(mdp: TabularMDP, per_pair: int, seed: int = 0) -> ModelEstimate:
    """Estimate ``mdp`` from ``per_pair`` sampled transitions of each pair (seeded)."""
    s, a, r, s2 = sample_transitions(mdp, per_pair, np.random.default_rng(seed))
    return estimate_model(s, a, r, s2, mdp, source=f"{int(per_pair)} samples per (s, a), seed {seed}")


def _index(x: Any, labels: tuple[str, ...], what: str, where: str) -> int:
    if isinstance(x, str) and x in labels:
        return labels.index(x)
    if isinstance(x, int) and not isinstance(x, bool) and 0 <= x < len(labels):
        return x
    if isinstance(x, str) and len(x) == 1 and what == "action":
        from bellmanrl.mdp.policy import parse_policy

        try:
            return int(parse_policy(x, action_labels=labels)[0])
        except Exception:  # noqa: BLE001 -- reported below with the file position
            pass
    raise ModelFileError(f"{where}: unknown {what} {x!r} (the model's {what}s are {', '.join(labels[:10])}"
                         f"{', ...' if len(labels) > 10 else ''})")


def estimate_from_episodes(episodes: list, template: TabularMDP, source: str = "episodes") -> ModelEstimate:
    """Estimate from recorded episodes (steps ``(state, action, reward)``) on ``template``'s labels.

    Consecutive steps give the transitions; the last step of each episode leads to the added
    terminal state :data:`END_STATE`.
    """
    s, a, r, s2 = [], [], [], []
    end = template.n_states
    for i, ep in enumerate(episodes, start=1):
        idx = []
        for j, (state, action, reward) in enumerate(ep, start=1):
            where = f"{source}: episode {i}, step {j}"
            if action is None:
                raise ModelFileError(f"{where}: estimating a model needs the action of every step ([state, action, reward])")
            idx.append((_index(state, template.state_labels, "state", where),
                        _index(action, template.action_labels, "action", where), reward))
        for j, (si, ai, ri) in enumerate(idx):
            s.append(si)
            a.append(ai)
            r.append(ri)
            s2.append(idx[j + 1][0] if j + 1 < len(idx) else end)
    return estimate_model(s, a, r, s2, template, source=f"{len(episodes)} episodes from {source}",
                          extra_terminal=END_STATE)


def compare_on_true_model(policy: np.ndarray, true_mdp: TabularMDP, epsilon: float = 1e-10) -> dict[str, Any]:
    """How a policy (e.g. greedy for an estimate) does on the true model: ``V_pi`` against ``V*``.

    Returns a dict with ``V_pi`` and ``V_star`` per state, their initial-distribution averages
    ``start_value`` and ``start_optimum``, and ``max_gap = max_s (V*(s) - V_pi(s))`` over
    non-terminal states; ``improper`` (a message) instead of ``V_pi`` when, under gamma = 1,
    the policy never terminates from some state.
    """
    from bellmanrl.planning.evaluation import evaluate_exact
    from bellmanrl.planning.policy_iteration import policy_iteration

    pol = np.asarray(policy, dtype=np.int64)[: true_mdp.n_states]
    star = policy_iteration(true_mdp, epsilon=epsilon)
    out: dict[str, Any] = {"V_star": star.V, "start_optimum": float(true_mdp.initial @ star.V)}
    try:
        V_pi = evaluate_exact(true_mdp, pol)
    except ImproperPolicyError as exc:
        out["improper"] = str(exc)
        return out
    open_ = ~true_mdp.terminal
    out.update(V_pi=V_pi, start_value=float(true_mdp.initial @ V_pi),
               max_gap=float(np.max(star.V[open_] - V_pi[open_])) if open_.any() else 0.0)
    return out
