"""Monte Carlo control with exploring starts (Sutton & Barto section 5.3, the algorithm of Fig. 5.2).

Every episode starts in a state and with an action drawn uniformly at random, then follows the
greedy policy of the current ``Q`` (exact ties broken at random); after the episode, each pair's
first visit moves ``Q(s, a)`` toward the return that followed it:

    Q(s, a) <- Q(s, a) + alpha_t [G_t - Q(s, a)],

``alpha_schedule="1/n"`` giving the book's average of returns. Exploring starts replace
exploration: no epsilon is used. The environment must be *resettable to a state*: it lists its
start states (``start_states()``) and honours ``reset(options={"state": s})``, as every bellmanrl
tabular environment and the :class:`~bellmanrl.envs.blackjack.BlackjackExploringStarts` wrapper of
Gymnasium's Blackjack do. A time-limit truncation bootstraps the tail from ``max_a Q`` of the last
state. Compiled twin: ``mc_exploring_starts_episode`` in :mod:`bellmanrl.tabular.kernels`.
"""

from __future__ import annotations

from bellmanrl.tabular import kernels
from bellmanrl.tabular.exploration import greedy_action
from bellmanrl.tabular.generic import GenericRun, play_episode
from bellmanrl.tabular.mc_control import first_visit_q_backup
from bellmanrl.tabular.spec import AlgorithmSpec
from bellmanrl.tabular.updates import row_max


def episode(run: GenericRun) -> tuple[float, int]:
    """One episode of Monte Carlo ES; returns (undiscounted return, steps)."""
    Q, A = run.Q, run.n_actions
    starts = run.start_states()
    start = starts[min(int(run.uniform() * len(starts)), len(starts) - 1)]
    a0 = min(int(run.uniform() * A), A - 1)
    states, actions, rewards, terminated, last = play_episode(
        run, lambda s, _: greedy_action(Q[s], run.uniform()), first_action=a0, options={"state": start})
    first_visit_q_backup(run, states, actions, rewards, 0.0 if terminated else row_max(Q[last]))
    return float(sum(rewards)), len(rewards)


#: What ``learn`` offers of this file (gathered by :mod:`bellmanrl.tabular.registry`).
SPECS = (
    AlgorithmSpec("mc-exploring-starts", "control", episode, kernels.CODE_MC_EXPLORING_STARTS,
                  summary="Monte Carlo control with exploring starts, greedy policy (Fig. 5.2)",
                  needs=("episodic", "start-state"), aliases=("mc-es",)),
)
