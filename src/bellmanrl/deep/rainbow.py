"""Rainbow (Hessel et al. 2018): C51 with Double targets, a dueling head, n-step returns,
prioritized replay and noisy networks, each a switch for ablations.

Reads top to bottom: the config (Rainbow's defaults: every component on), train, make_policy.
The head is C51's (:func:`bellmanrl.deep.c51.head`): categorical distribution, projected
target, cross-entropy loss that is also the priority. Exploration is by the factorised
Gaussian :class:`~bellmanrl.deep.networks.NoisyLinear` layers, redrawn before every update,
with no epsilon-greedy; evaluation acts with their mean weights. ``--set noisy=false`` brings
back epsilon-greedy; ``double``, ``dueling``, ``prioritized`` and ``n_step=1`` switch the others
off (all off is C51).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar


from bellmanrl.deep import c51, distributional

NAME = "rainbow"


@dataclass(frozen=True)
class Config(c51.Config):
    """Hyperparameters of Rainbow: C51's (its support included), with every component on by default
    (Hessel et al. 2018, Table 1)."""

    ALGO: ClassVar[str] = NAME

    double: bool = True
    """Double target: the online net picks the next action."""
    dueling: bool = True
    """Dueling head per atom."""
    noisy: bool = True
    """NoisyLinear layers explore; false: epsilon-greedy as in DQN."""
    n_step: int = 3
    """Length of the multi-step return."""
    prioritized: bool = True
    """Prioritized replay, priority = cross-entropy."""
    per_alpha: float = 0.5
    """Priority exponent (the paper's omega)."""
    optimizer_eps: float = 1.5e-4
    """Adam's epsilon (the paper's)."""


# The shared loop with this head: ``train(config, run, ...)`` and ``make_policy(checkpoint_state, config)``.
train, make_policy = distributional.learner(NAME, c51.head)
