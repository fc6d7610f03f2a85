"""The lecture's argument for a target network, measured: the same DQN with and without one.

Without a target network the bootstrap target ``r + gamma max_a Q(s', a)`` is computed by the
network being updated, so every update also moves its own target; on CartPole the mean max-Q
then climbs past what any return can justify (``1 / (1 - gamma)`` with reward 1 per step) and
learning suffers. :func:`compare_target_networks` trains both on the same seeds (same environments,
exploration draws and initial weights) and :func:`plot` draws mean max-Q with its spread over
seeds against steps, beside the returns. Used by ``examples/target_network.py`` and the deep
section of ``bellmanrl tour``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from bellmanrl.deep import dqn
from bellmanrl.deep.run import Run
from bellmanrl.deprecation import renamed

#: DQN on CartPole-v1 with rl-baselines3-zoo's schedule on a 64-64 network; only the target differs.
BASE = dict(env_id="CartPole-v1", learning_rate=2.3e-3, batch_size=64, learning_starts=1000, gamma=0.99,
            train_freq=256, gradient_steps=128, exploration_fraction=0.16, exploration_final_eps=0.04,
            hidden=(64, 64), log_interval=500)
#: The two variants: a target copied every 10 steps (so frozen through each training phase), and none.
VARIANTS = {"target network": {"target_update_interval": 10}, "no target network": {"target_update_interval": 0}}


@dataclass
class StudyResult:
    """Per variant: log-row steps, max-Q per seed and row (seeds x rows), returns and greedy scores."""

    steps: dict[str, np.ndarray]
    q_max: dict[str, np.ndarray]
    returns: dict[str, list[tuple[np.ndarray, np.ndarray]]]
    greedy: dict[str, list[float]]
    gamma: float


def compare_target_networks(seeds: Sequence[int], total_timesteps: int, eval_episodes: int = 5) -> StudyResult:
    """Train DQN with and without a target network on each seed; collect max-Q and returns."""
    from bellmanrl.deep.evaluation import run_episodes

    steps, q_max, returns, greedy = {}, {}, {}, {}
    for label, change in VARIANTS.items():
        rows, rets, scores = [], [], []
        for seed in seeds:
            cfg = dqn.Config(**{**BASE, **change}, total_timesteps=total_timesteps, buffer_size=total_timesteps,
                             seed=int(seed))
            run = Run(None, algo=dqn.NAME, config=cfg)
            res = dqn.train(cfg, run)
            logged = [(r["step"], r["q_max"]) for r in run.scalars if "q_max" in r]
            rows.append(logged)
            rets.append((res.episode_steps, res.episode_returns))
            ev, _ = run_episodes(dqn.make_policy(res.state, cfg), cfg.env_id, eval_episodes, 10_000)
            scores.append(float(np.mean(ev)))
        n = min(len(r) for r in rows)
        steps[label] = np.array([s for s, _ in rows[0][:n]])
        q_max[label] = np.array([[q for _, q in r[:n]] for r in rows])
        returns[label], greedy[label] = rets, scores
    return StudyResult(steps, q_max, returns, greedy, float(BASE["gamma"]))


def summary(result: StudyResult) -> list[str]:
    """One line per variant: final mean max-Q (range over seeds) and greedy returns."""
    lines = []
    for label in result.q_max:
        last = result.q_max[label][:, -1]
        lines.append(f"{label}: mean max-Q at the end {last.mean():.1f} (seeds {last.min():.1f} to {last.max():.1f}; "
                     f"no return exceeds {1 / (1 - result.gamma):.0f}), greedy return per seed "
                     f"{', '.join(f'{g:.0f}' for g in result.greedy[label])}")
    return lines


def plot(result: StudyResult, path: str | Path):
    """Mean max-Q with its min-max band over seeds against steps (left, log scale), returns (right)."""
    from bellmanrl.stats import moving_average
    from bellmanrl.viz.figure import new_figure, save_figure

    fig = new_figure(10, 4)
    ax_q, ax_r = fig.subplots(1, 2)
    for (label, q), color in zip(result.q_max.items(), ("tab:blue", "tab:red")):
        x = result.steps[label]
        ax_q.plot(x, q.mean(axis=0), color=color, label=f"{label} (mean of {q.shape[0]} seeds)")
        ax_q.fill_between(x, q.min(axis=0), q.max(axis=0), color=color, alpha=0.2)
        for i, (s, r) in enumerate(result.returns[label]):
            if r.size:
                ax_r.plot(s, moving_average(r, 10, mode="trailing"), color=color, alpha=0.6, lw=1, label=label if i == 0 else None)
    ax_q.axhline(1 / (1 - result.gamma), color="k", ls=":", lw=1, label="1 / (1 - gamma): no return is larger")
    ax_q.set_yscale("log")  # without a target the estimates grow by orders of magnitude
    ax_q.set(xlabel="environment steps", ylabel="mean max_a Q(s, a) on replayed states (log scale)",
             title="Q estimates, band = min to max over seeds")
    ax_r.set(xlabel="environment steps", ylabel="episode return (10-episode mean)", title="returns")
    ax_q.legend(fontsize=8)
    ax_r.legend(fontsize=8)
    save_figure(fig, path)
    return Path(path)


#: The former name of :func:`compare_target_networks`; kept for one release.
compare = renamed(compare_target_networks, "bellmanrl.deep.target_network_study.compare")

__all__ = ["BASE", "VARIANTS", "StudyResult", "compare", "compare_target_networks", "plot", "summary"]
