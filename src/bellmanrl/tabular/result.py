"""What a tabular learning run produced (:class:`LearnResult`), measured against the exact answer where a model exists."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bellmanrl.errors import ConfigError
from bellmanrl.mdp.model import TabularMDP
from bellmanrl.stats import final_return
from bellmanrl.tabular.config import TabularConfig
from bellmanrl.tabular.exact import evaluate_policy_exact, greedy_policy, optimal_values, start_value


@dataclass
class LearnResult:
    """Everything a tabular learning run produced.

    Tables are indexed by ``states`` (the environment's state indices ``0..S-1`` for
    ``Discrete`` observations; the observed keys in first-seen order otherwise).
    """

    algo: str
    config: TabularConfig
    path: str
    seeds: list[int]
    states: list[Any]
    #: Mean over seeds of the action values, ``(n_states, A)`` (None for prediction).
    Q: np.ndarray | None
    #: Per-seed action values, ``(seeds, n_states, A)`` (None for prediction).
    Q_per_seed: np.ndarray | None
    #: State values: ``max_a Q`` of the mean table (control) or the mean estimate (prediction).
    V: np.ndarray
    V_per_seed: np.ndarray
    #: Greedy policy of the mean Q (lowest index on ties); None for prediction.
    policy: np.ndarray | None
    #: Undiscounted return of every episode, ``(seeds, episodes)``.
    returns: np.ndarray
    #: Steps of every episode, ``(seeds, episodes)``.
    lengths: np.ndarray
    #: Per seed: mean return over the last 10% of episodes (at least one).
    final_returns: np.ndarray
    env_steps: int
    wall_seconds: float
    compile_seconds: float
    gamma: float
    #: Episodes after which the tracked curves were measured (empty without tracking).
    track_episodes: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    #: ``||V_learned - V_target||_inf`` over non-terminal states, ``(seeds, n_track)``; the target
    #: is V* for control and v_pi for prediction.
    value_error: np.ndarray | None = None
    #: Root-mean-square version of ``value_error`` over non-terminal states.
    value_rmse: np.ndarray | None = None
    #: Exact start-state value of the greedy policy at each tracked episode, ``(seeds, n_track)``.
    greedy_value: np.ndarray | None = None
    #: V* (control) or v_pi (prediction) when a model exists, else None.
    V_target: np.ndarray | None = None
    #: Exact start value of the final greedy policy and of the optimum (control with a model).
    final_greedy_value: float | None = None
    optimal_start_value: float | None = None
    mdp: TabularMDP | None = field(default=None, repr=False)

    @property
    def steps_per_second(self) -> float:
        """Environment steps per wall-clock second (compilation excluded)."""
        return self.env_steps / self.wall_seconds if self.wall_seconds > 0 else float("inf")

    @property
    def V_star(self) -> np.ndarray | None:
        """Alias of ``V_target`` for control runs."""
        return self.V_target

    def q_table(self) -> dict[Any, np.ndarray]:
        """The mean table as ``{state: Q row}``."""
        if self.Q is None:
            raise ConfigError(f"{self.algo} is a prediction algorithm: it learns V, not Q")
        return {s: self.Q[i] for i, s in enumerate(self.states)}

    def summary(self) -> str:
        """A few lines for people."""
        lines = [
            f"{self.algo} on the {self.path} path: {len(self.seeds)} seed(s) x {self.config.episodes} episodes, "
            f"{self.env_steps:,} env steps in {self.wall_seconds:.3f} s ({self.steps_per_second:,.0f} steps/s; "
            f"compile {self.compile_seconds:.2f} s)",
            "final return (mean of last 10% of episodes) per seed: "
            + ", ".join(f"{x:.3f}" for x in self.final_returns),
        ]
        if self.final_greedy_value is not None and self.optimal_start_value is not None:
            lines.append(
                f"greedy policy's exact start value {self.final_greedy_value:.4f} vs optimum {self.optimal_start_value:.4f}"
            )
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready summary (what ``bellmanrl learn --json`` prints)."""
        mean_curve = self.returns.mean(axis=0)
        step = max(1, mean_curve.size // 200)
        out: dict[str, Any] = {
            "algo": self.algo,
            "path": self.path,
            "episodes": self.config.episodes,
            "seeds": self.seeds,
            "gamma": self.gamma,
            "states": [s if isinstance(s, (int, str)) else list(s) if isinstance(s, tuple) else str(s) for s in self.states],
            "Q": None if self.Q is None else self.Q,
            "V": self.V,
            "policy": None if self.policy is None else self.policy,
            "env_steps": self.env_steps,
            "wall_seconds": self.wall_seconds,
            "compile_seconds": self.compile_seconds,
            "steps_per_second": self.steps_per_second,
            "final_returns": self.final_returns,
            "learning_curve": {"episode": np.arange(0, mean_curve.size, step) + 1, "mean_return": mean_curve[::step]},
            "config": self.config.to_dict(),
        }
        if self.value_error is not None:
            out["tracking"] = {
                "episode": self.track_episodes,
                "value_error": self.value_error.mean(axis=0),
                "greedy_value": None if self.greedy_value is None else self.greedy_value.mean(axis=0),
            }
        if self.final_greedy_value is not None:
            out["greedy_start_value"] = self.final_greedy_value
            out["optimal_start_value"] = self.optimal_start_value
        return out


def finish(spec, config, chosen, seed_list, gamma, mdp, track_every, policy, *, exact=True, Q_seeds, V_seeds,
            returns, lengths, snaps, wall, compile_s, states) -> LearnResult:
    """The :class:`LearnResult` of a run from either path's tables and curves; with a model (and ``exact``),
    its distance to the exact answer."""
    if mdp is not None and len(states) == mdp.n_states and mdp.terminal.any():
        # terminal states have value 0 by definition; their never-updated entries hold q_init
        if Q_seeds is not None:
            Q_seeds[:, mdp.terminal, :] = 0.0
        if V_seeds is not None:
            V_seeds[:, mdp.terminal] = 0.0
    final = final_return(returns, axis=1)
    if spec.kind == "control":
        Q = Q_seeds.mean(axis=0)
        V_seeds = Q_seeds.max(axis=2)
        V = Q.max(axis=1)
        pi = greedy_policy(Q)
    else:
        Q, pi = None, None
        V = V_seeds.mean(axis=0)
    res = LearnResult(
        algo=spec.name, config=config, path=chosen, seeds=seed_list, states=states, Q=Q, Q_per_seed=Q_seeds, V=V,
        V_per_seed=V_seeds, policy=pi, returns=returns, lengths=lengths, final_returns=final,
        env_steps=int(lengths.sum()), wall_seconds=float(wall), compile_seconds=float(compile_s), gamma=float(gamma),
        mdp=mdp,
    )
    if mdp is None or len(states) != mdp.n_states or not exact:
        return res
    m = mdp if gamma == mdp.gamma else mdp.with_gamma(gamma)
    keep = ~m.terminal
    if spec.kind == "control":
        target = optimal_values(mdp, gamma)  # cached per model and discount
        res.optimal_start_value = start_value(m, target)
        res.final_greedy_value = start_value(m, evaluate_policy_exact(m, pi))
    else:
        pol = np.full((m.n_states, m.n_actions), 1.0 / m.n_actions) if policy is None or callable(policy) else policy
        target = evaluate_policy_exact(m, pol)
    res.V_target = target
    if track_every and snaps is not None and snaps.shape[1] > 0:
        K, n = snaps.shape[0], snaps.shape[1]
        err = np.zeros((K, n))
        rmse = np.zeros((K, n))
        gv = np.zeros((K, n)) if spec.kind == "control" else None
        for k in range(K):
            for j in range(n):
                snap = snaps[k, j]
                v = snap.max(axis=1) if spec.kind == "control" else snap
                d = (v - target)[keep]
                err[k, j] = float(np.max(np.abs(d))) if d.size else 0.0
                rmse[k, j] = float(np.sqrt(np.mean(d**2))) if d.size else 0.0
                if gv is not None:
                    gv[k, j] = start_value(m, evaluate_policy_exact(m, greedy_policy(snap)))
        res.track_episodes = (np.arange(n) + 1) * int(track_every)
        res.value_error, res.value_rmse, res.greedy_value = err, rmse, gv
    return res


__all__ = ["LearnResult", "finish"]
