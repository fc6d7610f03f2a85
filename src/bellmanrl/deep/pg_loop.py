"""The bookkeeping around a rollout learner's loop (A2C, PPO): the counterpart of
:mod:`bellmanrl.deep.q_loop` for the on-policy family.

Each algorithm file keeps its network, its optimizer, its targets and losses and the order of
its loop; :class:`RolloutLoop` holds what both do identically around them: the environments
(:func:`~bellmanrl.deep.envs.start_training`), the rollout buffer and the episodes in progress,
the sampler's generator (restored on resume), collecting a rollout
(:func:`~bellmanrl.deep.rollout.collect_rollout`), the checkpoint, and the end of an update and
of the run.
"""

from __future__ import annotations

from typing import Callable

import torch

from bellmanrl.deep.envs import EpisodeStats, start_training
from bellmanrl.deep.pg_checkpoint import start_sampler, training_state
from bellmanrl.deep.rollout import Rollout, collect_rollout
from bellmanrl.deep.run import Run, TrainResult


class RolloutLoop:
    """Environments, rollout buffer, sampler and step count of one single-seed rollout learner.

    Made at the top of ``train`` (``config`` has ``n_steps`` and ``n_envs``); the algorithm
    builds its network for ``info`` and its optimizer, calls :meth:`begin`, then per iteration
    :meth:`collect`, its update, and :meth:`end_update`; ``return loop.finish()`` ends it.
    """

    def __init__(self, config, run: Run | None, resume_state: dict | None, env_fn: Callable | None, name: str):
        self.config, self.resume_state = config, resume_state
        self.run, self.step, self.envs, self.obs, self.info = start_training(config, run, resume_state, env_fn, name)
        self.envs.copy = False  # no deep copy of each step's observations: collect_rollout copies them into its buffer
        obs_dim, discrete, act_dim = self.info[:3]
        self.buf = Rollout.empty(config.n_steps, config.n_envs, obs_dim, discrete, act_dim)
        self.tracker = EpisodeStats(config.n_envs)
        self.model = self.opt = self.gen = None

    def begin(self, model, opt: torch.optim.Optimizer, progress: bool = False) -> torch.Generator:
        """Seed (or restore, when resuming) the sampler, the network and the optimizer; start the run.
        Returns the sampler's generator."""
        self.model, self.opt = model, opt
        self.gen = start_sampler(self.config.seed, self.resume_state, model, opt)
        self.run.start(self.config.total_timesteps, progress=progress, start_step=self.step)
        return self.gen

    def running(self) -> bool:
        return self.step < self.config.total_timesteps and not self.run.should_stop

    def collect(self) -> Rollout:
        """The next rollout under the current policy (finished episodes logged); advances :attr:`step`."""
        low, high = self.info[3:5]
        self.obs, self.step = collect_rollout(self.envs, self.model, self.buf, self.obs, self.gen, self.tracker,
                                              self.run, self.step, low, high)
        return self.buf

    def state(self) -> dict:
        """The checkpoint (:func:`~bellmanrl.deep.pg_checkpoint.training_state`)."""
        return training_state(self.model, self.opt, self.gen, self.step, self.info)

    def end_update(self, loss: float) -> bool:
        """After an update: False (the run stops) when ``loss`` is not finite, else a checkpoint when one is due."""
        if not self.run.check_finite(self.step, loss):
            return False
        self.run.maybe_checkpoint(self.step, self.state)
        return True

    def finish(self) -> TrainResult:
        """Close the environments; write the final checkpoint (unless the run stopped on NaN)."""
        self.envs.close()
        return self.run.finish(self.step, self.state)
