"""Blackjack as an exact model (Sutton & Barto Example 5.1), and a wrapper that gives Gymnasium's
``Blackjack-v1`` exploring starts.

:func:`blackjack_mdp` builds the infinite-deck game as a :class:`~bellmanrl.mdp.TabularMDP` of the
book's 200 decision states -- player sum 12..21, dealer's showing card 1 (ace)..10, usable ace or
not -- plus three terminal outcomes (lose, draw, win). Cards are drawn with replacement: 1..9 with
probability 1/13 each, 10 (ten, jack, queen, king) with 4/13. Below 12 the player always hits (no
risk of busting), so those hands are not decisions: the initial distribution is that of the deal
after those forced hits. Sticking hands the turn to the dealer, who hits below 17 and sticks on any
17 or more (a soft 17 included); her outcome distribution for each showing card is computed exactly,
so ``stick`` moves straight to a terminal outcome with the right probabilities. Actions follow
Gymnasium: 0 stick, 1 hit. Rewards: +1 win, 0 draw, -1 loss, paid on entering the outcome.

Because the model is exact, value iteration gives the optimal policy of Fig. 5.2 (with gamma = 1),
and the learners' compiled path samples episodes from the same arrays.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import gymnasium
import numpy as np

from bellmanrl.envs.tabular_env import TabularEnv
from bellmanrl.errors import ConfigError
from bellmanrl.mdp.model import TabularMDP

__all__ = ["BlackjackEnv", "BlackjackExploringStarts", "blackjack_mdp", "dealer_outcomes", "blackjack_state", "blackjack_triple"]

#: Probability of each card value 1..10 in an infinite deck (index 0 unused).
CARD_PROBS = np.array([0.0] + [1.0 / 13.0] * 9 + [4.0 / 13.0])
STICK, HIT = 0, 1
N_DECISIONS = 200
LOSE, DRAW, WIN = 200, 201, 202


def blackjack_state(player: int, dealer: int, usable_ace: bool | int) -> int:
    """Index of the decision state (player sum 12..21, dealer card 1..10, usable ace)."""
    if not (12 <= int(player) <= 21 and 1 <= int(dealer) <= 10):
        raise ConfigError(f"no Blackjack decision state for player sum {player}, dealer card {dealer}")
    return (int(player) - 12) * 20 + (int(dealer) - 1) * 2 + int(bool(usable_ace))


def blackjack_triple(s: int) -> tuple[int, int, int]:
    """``(player sum, dealer card, usable ace)`` of decision state ``s`` (inverse of :func:`blackjack_state`)."""
    if not (0 <= int(s) < N_DECISIONS):
        raise ConfigError(f"state {s} is not a Blackjack decision state (0..199)")
    p, rest = divmod(int(s), 20)
    d, u = divmod(rest, 2)
    return p + 12, d + 1, u


def _add_card(total: int, soft: bool, card: int) -> tuple[int, bool]:
    """A hand's (total, soft) after one more card; an ace counts 11 while that does not bust."""
    total += card
    if card == 1 and not soft and total + 10 <= 21:
        total, soft = total + 10, True
    if total > 21 and soft:
        total, soft = total - 10, False
    return total, soft


@lru_cache(maxsize=None)
def _dealer_from(total: int, soft: bool) -> tuple[float, ...]:
    """Distribution of the dealer's final total 17..21 and bust (index 5) from a hand she must play on."""
    if total > 21:
        return (0.0,) * 5 + (1.0,)
    if total >= 17:
        out = [0.0] * 6
        out[total - 17] = 1.0
        return tuple(out)
    out = np.zeros(6)
    for card in range(1, 11):
        out += CARD_PROBS[card] * np.array(_dealer_from(*_add_card(total, soft, card)))
    return tuple(out)


def dealer_outcomes(showing: int) -> np.ndarray:
    """``P(final total = 17, ..., 21, bust)`` for the dealer's showing card (her hidden card is drawn first)."""
    start = (11, True) if showing == 1 else (showing, False)
    out = np.zeros(6)
    for card in range(1, 11):  # the hidden card: she always has two cards before deciding
        out += CARD_PROBS[card] * np.array(_dealer_from(*_add_card(*start, card)))
    return out


def _deal_distribution() -> np.ndarray:
    """Probability of each decision state as the first one met: two cards, forced hits below 12."""
    hands: dict[tuple[int, bool], float] = {}
    for c1 in range(1, 11):
        for c2 in range(1, 11):
            t, soft = _add_card(*_add_card(0, False, c1), c2)
            hands[(t, soft)] = hands.get((t, soft), 0.0) + CARD_PROBS[c1] * CARD_PROBS[c2]
    final: dict[tuple[int, bool], float] = {}
    while hands:
        (t, soft), p = hands.popitem()
        if t >= 12:
            final[(t, soft)] = final.get((t, soft), 0.0) + p
            continue
        for c in range(1, 11):
            key = _add_card(t, soft, c)
            hands[key] = hands.get(key, 0.0) + p * CARD_PROBS[c]
    init = np.zeros(N_DECISIONS + 3)
    for (t, soft), p in final.items():
        for d in range(1, 11):
            init[blackjack_state(t, d, soft)] += p * CARD_PROBS[d]
    return init / init.sum()


def blackjack_mdp(gamma: float = 1.0) -> TabularMDP:
    """The exact infinite-deck Blackjack model: 200 decision states and 3 terminal outcomes (see module)."""
    S, A = N_DECISIONS + 3, 2
    P = np.zeros((S, A, S))
    R = np.zeros((S, A, S))
    for s in range(N_DECISIONS):
        player, dealer, usable = blackjack_triple(s)
        out = dealer_outcomes(dealer)
        for i, prob in enumerate(out):  # stick: the dealer plays
            final = 17 + i
            o = WIN if i == 5 or player > final else DRAW if player == final else LOSE
            P[s, STICK, o] += prob
        for card in range(1, 11):  # hit
            t, soft = _add_card(player, bool(usable), card)
            s2 = LOSE if t > 21 else blackjack_state(t, dealer, soft)
            P[s, HIT, s2] += CARD_PROBS[card]
    R[:, :, WIN] = 1.0
    R[:, :, LOSE] = -1.0
    for o in (LOSE, DRAW, WIN):
        P[o, :, o] = 1.0
        R[o, :, o] = 0.0
    labels = [f"{p}/{d}/{'ace' if u else 'no-ace'}" for p, d, u in map(blackjack_triple, range(N_DECISIONS))]
    return TabularMDP(P, R, gamma, terminal=[LOSE, DRAW, WIN], initial=_deal_distribution(),
                      state_labels=labels + ["lose", "draw", "win"], action_labels=["stick", "hit"],
                      name="Blackjack (infinite deck)")


class BlackjackEnv(TabularEnv):
    """Blackjack with an infinite deck as an exact model: 200 decision states, stick or hit.

    ## Description
    Sutton & Barto Example 5.1, the rules of Gymnasium's ``Blackjack-v1`` without naturals: get a
    sum closer to 21 than the dealer without going over. See :func:`blackjack_mdp`.

    ## Spaces
    Observation ``Discrete(203)``: decision state ``(sum - 12) * 20 + (card - 1) * 2 + usable ace``
    (:func:`blackjack_triple` decodes it), then 200 lose, 201 draw, 202 win. Action ``Discrete(2)``:
    0 stick, 1 hit.

    ## Rewards
    +1 win, 0 draw, -1 loss, at the end.

    ## Starting state
    The deal (after the forced hits below 12); ``reset(options={"state": s})`` starts in ``s``.

    ## Version history
    - v0: first version.
    """

    def __init__(self, render_mode: str | None = None, gamma: float = 1.0) -> None:
        super().__init__(blackjack_mdp(gamma), render_mode=render_mode)


class BlackjackExploringStarts(gymnasium.Wrapper):
    """Gymnasium's ``Blackjack-v1`` with exploring starts: ``reset(options={"state": (sum, card, ace)})``.

    The wrapped game deals a hand with that player sum, usable ace and dealer showing card (the
    dealer's hidden card is drawn as usual), so Monte Carlo with exploring starts can run on the
    generic path: :meth:`start_states` lists the book's 200 decision states as observations.

    >>> import gymnasium
    >>> env = BlackjackExploringStarts(gymnasium.make("Blackjack-v1"))
    >>> env.reset(seed=0, options={"state": (13, 2, 1)})[0]
    (13, 2, 1)
    """

    def start_states(self) -> list[tuple[int, int, int]]:
        """The 200 decision states ``(player sum, dealer card, usable ace)``."""
        return [blackjack_triple(s) for s in range(N_DECISIONS)]

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed)
        if options and "state" in options:
            player, dealer, usable = (int(x) for x in options["state"])
            blackjack_state(player, dealer, usable)  # validates
            base = self.env.unwrapped
            if usable:
                hand = [1, player - 11]
            elif player <= 20:
                hand = [10, player - 10]
            else:
                hand = [10, 9, 2]
            base.player = hand
            base.dealer = [dealer, base.dealer[1]]
            obs = base._get_obs()
        return obs, info


from bellmanrl.envs.registry import register_env  # noqa: E402

register_env("bellmanrl/Blackjack-v0", "bellmanrl.envs.blackjack:BlackjackEnv",
             "Blackjack, infinite deck, exact model: 200 decision states, stick or hit (Sutton & Barto Example 5.1)",
             mdp_factory=blackjack_mdp)
