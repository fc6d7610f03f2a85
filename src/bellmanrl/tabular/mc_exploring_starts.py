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

from bellmanrl.tabular.exploration import greedy_action
from bellmanrl.tabular.generic import GenericRun, play_episode
from bellmanrl.tabular.updates import discounted_returns, first_visit_flags, mc_update, row_max

NAME = "mc-exploring-starts"
KIND = "control"
TABLES = 1


def episode(run: GenericRun) -> tuple[float, int]:
    """One episode of Monte Carlo ES; returns (undiscounted return, steps)."""
    Q, A = run.Q, run.n_actions
    starts = run.start_states()
    start = starts[min(int(run.uniform() * len(starts)), len(starts) - 1)]
    a0 = min(int(run.uniform() * A), A - 1)
    states, actions, rewards, terminated, last = play_episode(
        run, lambda s, _: greedy_action(Q[s], run.uniform()), first_action=a0, options={"state": start})
    returns = discounted_returns(rewards, run.gamma, 0.0 if terminated else row_max(Q[last]))
    pairs = list(zip(states, actions))
    for (st, at), g, first in zip(pairs, returns, first_visit_flags(pairs)):
        if first:
            Q[st][at] = mc_update(Q[st][at], g, run.rate(st, at))
    return float(sum(rewards)), len(rewards)
