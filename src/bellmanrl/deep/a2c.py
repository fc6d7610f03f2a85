"""Advantage actor-critic (A2C), the synchronous batched form of A3C (Mnih et al. 2016).

Reads top to bottom: the config, the network (:class:`~bellmanrl.deep.networks.ActorCritic`),
the loop. Each iteration collects ``n_steps`` steps from ``n_envs`` vectorized environments and
makes **one** gradient step on ``-A log pi(a|s) + vf_coef (V - R)^2 - ent_coef H``, where the
target ``R`` is either

* ``returns = "nstep"``: the ``n``-step return ``r_t + ... + gamma^(n-1) r_{t+n-1} + gamma^n V(s_{t+n})``
  cut at the rollout end (``n = n_step``; ``n_step >= n_steps`` is the classic A2C target), or
* ``returns = "gae"``: ``GAE(lambda) + V`` (Stable-Baselines3's A2C, ``gae_lambda = 1`` by default),

and the advantage is ``A = R - V(s)``. A truncated episode bootstraps from ``V`` of its real
last observation, a terminated one does not. The optimizer is RMSprop (alpha 0.99, eps 1e-5) as
in the paper and SB3, or Adam.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, ClassVar

import numpy as np
import torch

from bellmanrl.deep import policy_gradient_math as pgm
from bellmanrl.deep.envs import EpisodeStats, make_envs, space_info
from bellmanrl.deep.networks import ActorCritic
from bellmanrl.deep.pg_checkpoint import policy_from_checkpoint, restore_training, training_state
from bellmanrl.deep.pg_config import PGConfig
from bellmanrl.deep.rollout import Rollout, collect_rollout
from bellmanrl.deep.run import Run, set_torch_threads

NAME = "a2c"


@dataclass(frozen=True)
class Config(PGConfig):
    """Hyperparameters of A2C; the defaults are Stable-Baselines3's with zoo's CartPole-v1 n_envs.

    Attributes
    ----------
    n_steps : Steps per environment per update.
    returns : Critic target: "gae" (GAE(lambda) + V) or "nstep" (n-step returns).
    gae_lambda : GAE parameter (with returns = "gae"; 1.0 = Monte-Carlo within the rollout).
    n_step : n of the n-step returns (with returns = "nstep").
    learning_rate : Initial learning rate.
    lr_schedule : "constant" or "linear" (anneal to 0 over total_timesteps).
    optimizer : "rmsprop" (alpha 0.99, as SB3) or "adam".
    optimizer_eps : Epsilon of the optimizer.
    vf_coef : Weight of the value loss.
    max_grad_norm : Global gradient-norm clip.
    normalize_advantage : Normalize advantages over each rollout.
    """

    ALGO: ClassVar[str] = NAME

    n_steps: int = 5
    returns: str = "gae"
    gae_lambda: float = 1.0
    n_step: int = 5
    learning_rate: float = 7e-4
    lr_schedule: str = "constant"
    optimizer: str = "rmsprop"
    optimizer_eps: float = 1e-5
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    normalize_advantage: bool = False

    #: Old names of renamed fields, still read from config files and saved runs for one release.
    RENAMED_FIELDS: ClassVar[dict[str, str]] = {"nstep": "n_step"}

    def __post_init__(self):
        super().__post_init__()
        need = self.need
        need(self.n_steps >= 1, f"n_steps must be >= 1, got {self.n_steps}")
        need(self.returns in ("gae", "nstep"), f"returns must be 'gae' or 'nstep', got {self.returns!r}")
        need(0.0 <= self.gae_lambda <= 1.0, f"gae_lambda must lie in [0, 1], got {self.gae_lambda}")
        need(self.n_step >= 1, f"n_step must be >= 1, got {self.n_step}")
        need(self.lr_schedule in ("constant", "linear"),
             f"lr_schedule must be 'constant' or 'linear', got {self.lr_schedule!r}")
        need(self.optimizer in ("rmsprop", "adam"), f"optimizer must be 'rmsprop' or 'adam', got {self.optimizer!r}")
        need(self.max_grad_norm > 0, f"max_grad_norm must be positive, got {self.max_grad_norm}")


def build_model(config, info: tuple) -> ActorCritic:
    """The actor-critic network of ``config`` for ``info = space_info(envs)``."""
    obs_dim, discrete, act_dim, _, _ = info[:5]
    return ActorCritic(obs_dim, discrete, act_dim, config.hidden, config.activation, critic=True,
                       ortho_init=config.ortho_init, log_std_init=config.log_std_init,
                       image=getattr(info, "image", None))


def _optimizer(config, params) -> torch.optim.Optimizer:
    if config.optimizer == "rmsprop":
        return torch.optim.RMSprop(params, lr=config.learning_rate, alpha=0.99, eps=config.optimizer_eps,
                                   foreach=True)
    return torch.optim.Adam(params, lr=config.learning_rate, eps=config.optimizer_eps, foreach=True)


def train(config: Config, run: Run | None = None, *, resume_state: dict | None = None, progress: bool = False,
          env_fn: Callable | None = None):
    """Train A2C; return the run's :class:`~bellmanrl.deep.run.TrainResult`."""
    run = run if run is not None else Run(None, algo=NAME, config=config)
    set_torch_threads(config.torch_threads)
    torch.manual_seed(config.seed)
    step = int(resume_state["step"]) if resume_state else 0
    envs, obs = make_envs(config.env_id, config.n_envs, config.seed, step, env_kwargs=config.env_kwargs,
                          gym_packages=config.gym_packages, env_fn=env_fn)
    envs.copy = False  # no deep copy of each step's observations: collect_rollout copies them into its buffer
    info = space_info(envs)
    obs_dim, discrete, act_dim, low, high = info[:5]
    model = build_model(config, info)
    opt = _optimizer(config, model.parameters())
    gen = torch.Generator().manual_seed(config.seed)
    if resume_state:
        restore_training(resume_state, model, opt, gen)

    def state_fn() -> dict:
        return training_state(model, opt, gen, step, info)

    T, N = config.n_steps, config.n_envs
    buf = Rollout.empty(T, N, obs_dim, discrete, act_dim)
    tracker = EpisodeStats(N)
    n_batch = T * N
    params = list(model.parameters())
    run.start(config.total_timesteps, progress=progress, start_step=step)
    n_updates = 0
    while step < config.total_timesteps and not run.should_stop:
        obs, step = collect_rollout(envs, model, buf, obs, gen, tracker, run, step, low, high)
        if config.lr_schedule == "linear":
            for g in opt.param_groups:
                g["lr"] = pgm.linear_schedule(config.learning_rate, 0.0, step / config.total_timesteps)
        values = buf.values.numpy()
        if config.returns == "gae":
            adv, ret = pgm.gae(buf.rewards, values, buf.next_values(), buf.terminated, buf.truncated,
                               config.gamma, config.gae_lambda)
        else:
            ret = pgm.n_step_returns(buf.rewards, buf.terminated, buf.truncated, buf.next_values(),
                                     config.gamma, config.n_step)
            adv = ret - values
        b_obs = buf.obs.reshape(n_batch, obs_dim)
        b_act = buf.actions.reshape((n_batch,) if discrete else (n_batch, act_dim))
        b_adv = torch.from_numpy(adv.reshape(n_batch).astype(np.float32))
        b_ret = torch.from_numpy(ret.reshape(n_batch).astype(np.float32))
        if config.normalize_advantage:
            b_adv = pgm.normalize(b_adv)

        logp, entropy = model.log_prob_entropy(b_obs, b_act)
        pg_loss = -(b_adv * logp).mean()
        v_loss = pgm.clipped_value_loss(model.value(b_obs), b_ret)
        ent = entropy.mean()
        loss = pg_loss + config.vf_coef * v_loss - config.ent_coef * ent
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(params, config.max_grad_norm, foreach=True)
        opt.step()
        n_updates += 1
        loss_value = float(loss.detach())
        if n_updates % 20 == 0 or not np.isfinite(loss_value):
            # Stable-Baselines3's names; entropy_loss is minus the entropy, one update per rollout
            run.log_scalars(step, {"loss": loss_value, "policy_loss": float(pg_loss.detach()), "value_loss": float(v_loss.detach()),
                                   "entropy_loss": -float(ent.detach()), "explained_variance": pgm.explained_variance(values, ret),
                                   "learning_rate": opt.param_groups[0]["lr"], "n_updates": step // n_batch,
                                   **({} if model.discrete else {"std": float(model.log_std.detach().exp().mean())})})
        if not run.check_finite(step, loss_value):
            break
        run.maybe_checkpoint(step, state_fn)
    envs.close()
    return run.finish(step, state_fn)


def make_policy(checkpoint_state: dict, config: Config):
    """``act(obs_batch, deterministic) -> actions`` from a checkpoint, for evaluate and record."""
    return policy_from_checkpoint(build_model, checkpoint_state, config)
