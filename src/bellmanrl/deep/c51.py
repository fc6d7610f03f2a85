"""C51: categorical distributional DQN (Bellemare, Dabney and Munos 2017).

Reads top to bottom: the config, the head (support, mean, target, loss), train, make_policy.

The return of each action is a categorical distribution over ``n_atoms`` fixed atoms
``z_i`` equally spaced in ``[v_min, v_max]``; the network gives their logits. The greedy action
maximises the mean ``sum_i p_i z_i``. The target is the distribution of ``r + discount Z'``
for the next state's bootstrap action (chosen by the online net with ``double``), projected
back onto the atoms (:func:`~bellmanrl.deep.value_targets.categorical_projection`), and the
loss is the cross-entropy to it, which is also the priority with prioritized replay. Replay,
n-step returns, the target network and exploration are the loop shared with QR-DQN and
Rainbow (:mod:`bellmanrl.deep.distributional`), itself DQN's.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch

from bellmanrl.deep import distributional
from bellmanrl.deep.distributional import DistributionalConfig, Head
from bellmanrl.deep.value_targets import categorical_cross_entropy, categorical_projection

NAME = "c51"


@dataclass(frozen=True)
class Config(DistributionalConfig):
    """Hyperparameters of C51: DQN's (SB3's names) plus the support of the distribution."""

    ALGO: ClassVar[str] = NAME

    n_atoms: int = 51
    """Atoms of the categorical distribution (51 in the paper)."""
    v_min: float = -10.0
    """Lowest atom: returns below it are clipped to it."""
    v_max: float = 10.0
    """Highest atom: returns above it are clipped to it."""

    def __post_init__(self):
        super().__post_init__()
        check_support(self)


def check_support(config) -> None:
    """Validate ``n_atoms``, ``v_min`` and ``v_max`` of a categorical learner's config."""
    config.need(config.n_atoms >= 2, f"n_atoms must be >= 2, got {config.n_atoms}")
    config.need(config.v_min < config.v_max, f"need v_min < v_max, got {config.v_min}, {config.v_max}")


def support(config) -> torch.Tensor:
    """The atoms ``z_i = v_min + i (v_max - v_min) / (n_atoms - 1)``."""
    return torch.linspace(config.v_min, config.v_max, config.n_atoms)


def head(config) -> Head:
    """C51's head: logits per atom, mean by the support, projected target, cross-entropy loss."""
    z = support(config)

    def expected_q(logits: torch.Tensor) -> torch.Tensor:
        return (logits.softmax(dim=-1) * z.to(logits.device)).sum(dim=-1)

    def target(next_logits: torch.Tensor, r: torch.Tensor, d: torch.Tensor) -> torch.Tensor:
        return categorical_projection(next_logits.softmax(dim=-1), r, d, z.to(next_logits.device))

    def loss_fn(logits: torch.Tensor, target_probs: torch.Tensor) -> torch.Tensor:
        return categorical_cross_entropy(logits.log_softmax(dim=-1), target_probs)

    return Head(loss="categorical", n_outputs=config.n_atoms, expected_q=expected_q, target=target, loss_fn=loss_fn)


# The shared loop with this head: ``train(config, run, ...)`` and ``make_policy(checkpoint_state, config)``.
train, make_policy = distributional.learner(NAME, head)
