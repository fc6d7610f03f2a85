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
from typing import Callable, ClassVar

import numpy as np

from bellmanrl.deep import c51, distributional
from bellmanrl.deep.run import Run, TrainResult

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


def train(config: Config, run: Run | None = None, *, resume_state: dict | None = None, progress: bool = False,
          env_fn: Callable | None = None) -> TrainResult:
    """Train Rainbow as ``config`` says (see :func:`bellmanrl.deep.distributional.train`)."""
    return distributional.train(config, c51.head(config), NAME, run, resume_state=resume_state,
                                progress=progress, env_fn=env_fn)


def make_policy(checkpoint_state: dict, config: Config) -> Callable[[np.ndarray, bool], np.ndarray]:
    """``act(obs_batch, deterministic)``: greedy by the expected return, noisy layers at their mean."""
    return distributional.make_policy(checkpoint_state, config, c51.head(config))
