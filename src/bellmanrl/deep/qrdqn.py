"""QR-DQN: distributional DQN by quantile regression (Dabney, Rowland, Bellemare and Munos 2018).

Reads top to bottom: the config, the head (mean, target, loss), train, make_policy.

The return of each action is represented by ``n_quantiles`` values ``theta_i``, the quantiles at
levels ``tau_hat_i = (2i + 1) / (2N)``; no support to choose. The greedy action maximises their
mean; the target samples are ``r + discount theta'_j`` of the next state's bootstrap action,
and the loss is the quantile Huber loss
(:func:`~bellmanrl.deep.value_targets.quantile_huber_loss`), the same as sb3-contrib's QR-DQN,
so that rl-baselines3-zoo's hyperparameters (``--preset zoo``) mean the same here. The loop is
the one shared with C51 and Rainbow (:mod:`bellmanrl.deep.distributional`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch

from bellmanrl.deep import distributional
from bellmanrl.deep.distributional import DistributionalConfig, Head
from bellmanrl.deep.value_targets import quantile_huber_loss

NAME = "qrdqn"


@dataclass(frozen=True)
class Config(DistributionalConfig):
    """Hyperparameters of QR-DQN: DQN's (SB3's names) plus the number of quantiles."""

    ALGO: ClassVar[str] = NAME

    n_quantiles: int = 200
    """Quantiles per action (sb3-contrib's default; the zoo uses 10 to 170)."""
    kappa: float = 1.0
    """Threshold of the quantile Huber loss."""

    def __post_init__(self):
        super().__post_init__()
        self.need(self.n_quantiles >= 1, f"n_quantiles must be >= 1, got {self.n_quantiles}")
        self.need(self.kappa > 0, f"kappa must be > 0, got {self.kappa}")


def head(config: Config) -> Head:
    """QR-DQN's head: quantiles per action, their mean, shifted-and-scaled targets, quantile Huber loss."""

    def expected_q(quantiles: torch.Tensor) -> torch.Tensor:
        return quantiles.mean(dim=-1)

    def target(next_quantiles: torch.Tensor, r: torch.Tensor, d: torch.Tensor) -> torch.Tensor:
        return r[:, None] + d[:, None] * next_quantiles

    def loss_fn(quantiles: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
        return quantile_huber_loss(quantiles, targets, config.kappa)

    return Head(loss="quantile_huber", n_outputs=config.n_quantiles, expected_q=expected_q, target=target,
                loss_fn=loss_fn)


# The shared loop with this head: ``train(config, run, ...)`` and ``make_policy(checkpoint_state, config)``.
train, make_policy = distributional.learner(NAME, head)
