"""K seeds of one policy-gradient algorithm trained together: what each seed owns, and its run.

``ppo.train_seeds`` and ``a2c.train_seeds`` batch the arithmetic of K seeds
(:mod:`bellmanrl.deep.stacked`); everything else stays per seed, and lives here once:

* its environments (its own vector env of ``n_envs``, reset with its own seed, exactly as
  ``train`` makes them), its network (initialized under ``torch.manual_seed(seed)`` as ``train``
  does), its action/minibatch generator and the running returns of its envs;
* its :class:`~bellmanrl.deep.run.Run`: logs, checkpoints and the NaN stop. A checkpoint holds
  what a single-seed checkpoint holds (:func:`~bellmanrl.deep.pg_checkpoint.training_state`:
  the network's own weights, its optimizer row, its generator, the global torch RNG state its
  single run would have), so ``make_policy``, ``evaluate`` and ``resume`` treat it as one run.

A seed stops alone: when its loss goes non-finite, its run stops (keeping its last good
checkpoint), it is marked inactive and is no longer stepped or updated; the others go on.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import torch

from bellmanrl.deep.envs import EpisodeStats, SpaceInfo, make_envs, space_info, spaces_of
from bellmanrl.deep.networks import ActorCritic
from bellmanrl.deep.pg_checkpoint import restore_training, training_state
from bellmanrl.deep.rollout import Rollout, seed_major
from bellmanrl.deep.seed_envs import SeedEnvs
from bellmanrl.deep.run import Run, TrainResult, capture_rng, set_torch_threads
from bellmanrl.deep.stacked import StackedParams


class SeedBatch:
    """The per-seed state of K seeds trained together (see the module docstring).

    Attributes
    ----------
    models : seed ``k``'s :class:`ActorCritic`, its parameters views into ``params`` row ``k``.
    params : the :class:`~bellmanrl.deep.stacked.StackedParams` of the K models.
    obs : ``[K, n_envs, obs_dim]`` float32, each seed's current observations.
    buf : one :class:`~bellmanrl.deep.rollout.Rollout` of ``n_steps x K*n_envs`` (seed ``k`` in
        columns ``k*n_envs ...``).
    steps : environment steps of each seed; ``active`` : seeds still training.
    """

    def __init__(self, configs: list, runs: list[Run], resume_states: list[dict | None], build_model: Callable,
                 env_fn: Callable | None = None):
        c0 = configs[0]
        set_torch_threads(c0.torch_threads)
        self.configs, self.runs = configs, runs
        self.K, self.N = len(configs), c0.n_envs
        self.steps = np.array([int(s["step"]) if s else 0 for s in resume_states], dtype=np.int64)
        self.envs, self.models, self.rngs = [], [], []
        obs = []
        for k, (c, state) in enumerate(zip(configs, resume_states)):
            torch.manual_seed(c.seed)
            envs, o = make_envs(c.env_id, c.n_envs, c.seed, int(self.steps[k]), env_kwargs=c.env_kwargs,
                                gym_packages=c.gym_packages, env_fn=env_fn)
            envs.copy = False  # collect_seed_rollouts copies each step's observations
            self.envs.append(envs)
            self.info = space_info(envs)
            self.models.append(build_model(c, self.info))
            # what the global torch RNG holds in seed k's single run (nothing draws from it after init)
            self.rngs.append(state["rng"] if state else capture_rng({}))
            obs.append(np.asarray(o, dtype=np.float32).reshape(c.n_envs, -1))
        self.obs = np.stack(obs)
        self.seed_envs = SeedEnvs(self.envs)
        self.params = StackedParams(self.models)
        self.gens = [torch.Generator().manual_seed(c.seed) for c in configs]
        self.tracker = EpisodeStats(self.K * self.N)  # seed k's envs in kN ... kN+N-1
        self.resume_states = resume_states
        obs_dim, discrete, act_dim = self.info[:3]
        self.buf = Rollout.empty(c0.n_steps, self.K * self.N, obs_dim, discrete, act_dim)
        self.active = np.array([s < c.total_timesteps for s, c in zip(self.steps, configs)])
        self.results: list[TrainResult | None] = [None] * self.K
        self._opt_rows: list = []

    def restore(self, opt_rows: list) -> None:
        """Load each resumed seed's network, optimizer row and generator (``opt_rows[k]``:
        an object with FlatAdam-style ``state_dict`` / ``load_state_dict`` for seed ``k``)."""
        self._opt_rows = opt_rows
        for k, state in enumerate(self.resume_states):
            if state:
                restore_training(state, self.models[k], opt_rows[k], self.gens[k])

    def start(self, progress: bool) -> None:
        """Start each seed's run clock (the progress report, if any, follows seed 0)."""
        for k, run in enumerate(self.runs):
            run.start(self.configs[k].total_timesteps, progress=progress and k == 0, start_step=int(self.steps[k]))
        for k in np.flatnonzero(~self.active):
            self.finish(int(k))

    def state(self, k: int) -> dict:
        """Seed ``k``'s checkpoint, as its single run would write it."""
        out = training_state(self.models[k], self._opt_rows[k], self.gens[k], int(self.steps[k]), self.info)
        out["model"] = {name: t.clone() for name, t in out["model"].items()}  # own storage, not the K-seed buffer
        out["rng"] = self.rngs[k]
        return out

    def after_update(self, k: int, loss: float) -> None:
        """Seed ``k``'s end of an iteration: NaN check (stops it alone), checkpoint when due, finish when done."""
        run = self.runs[k]
        if not run.check_finite(int(self.steps[k]), loss):
            self.finish(k)
            return
        run.maybe_checkpoint(int(self.steps[k]), lambda: self.state(k))
        if self.steps[k] >= self.configs[k].total_timesteps or run.should_stop:
            self.finish(k)

    def finish(self, k: int) -> None:
        """End seed ``k``: close its envs, finish its run (final checkpoint unless it stopped on NaN)."""
        self.active[k] = False
        self.envs[k].close()
        self.results[k] = self.runs[k].finish(int(self.steps[k]), lambda: self.state(k))

    def live(self) -> list[int]:
        """The seeds still training."""
        return [int(k) for k in np.flatnonzero(self.active)]

    def seed_major(self, x):
        """``[T, K*N, ...]`` buffer rows to ``[K, T*N, ...]``, each seed's rows in single-run order."""
        return seed_major(x, self.K)


def plain_mlp_batchable(model: ActorCritic) -> bool:
    """Whether ``model`` can be stacked: plain MLP actor and critic (no image body, shared or not)."""
    from bellmanrl.deep.mlp_backprop import plain_mlp

    return model.critic is not None and model.trunk is None and plain_mlp(model.actor) is not None and plain_mlp(model.critic) is not None


def probe_info(config, env_fn: Callable | None = None) -> SpaceInfo:
    """The spaces of one environment of ``config`` (or of ``env_fn``), to decide whether seeds can be stacked."""
    if env_fn is None:
        return spaces_of(config)
    envs, _ = make_envs(config.env_id, 1, config.seed, env_fn=env_fn)
    try:
        return space_info(envs)
    finally:
        envs.close()
