"""One-step actor-critic: TD(0) critic and policy updated at every step (Sutton & Barto 2018, sec. 13.5).

Reads top to bottom: the config, the network, the loop. At every (vector) step ``t``:

    delta_t = r_t + gamma (1 - terminated_t) V(s_{t+1}) - V(s_t)
    critic:  minimize 0.5 delta_t^2 with V(s_{t+1}) held fixed (semi-gradient TD(0))
    actor:   minimize -delta_t log pi(a_t|s_t)            (delta_t held fixed)

``s_{t+1}`` is the real next observation -- for an episode that just ended, the final
observation from ``info["final_obs"]``, not the reset observation of the next episode. A
truncated step therefore bootstraps from ``V`` of where the episode was cut; a terminated step
has no bootstrap. With ``n_envs > 1`` the update averages the ``n_envs`` transitions of the step.
The book's ``I = gamma^t`` factor on the actor update is left out, as in common practice (it
only down-weights late steps); an entropy bonus is available.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, ClassVar

import numpy as np
import torch

from bellmanrl.deep.envs import EpisodeStats, start_training
from bellmanrl.deep.networks import ActorCritic, env_actions
from bellmanrl.deep.pg_checkpoint import policy_from_checkpoint, start_sampler, training_state
from bellmanrl.deep.pg_config import PGConfig
from bellmanrl.deep.run import Run

NAME = "actor-critic"


@dataclass(frozen=True)
class Config(PGConfig):
    """Hyperparameters of the one-step actor-critic (no rl-baselines3-zoo entry; these are ours).

    Attributes
    ----------
    learning_rate : Adam learning rate of the actor.
    value_learning_rate : Adam learning rate of the critic.
    max_grad_norm : Global gradient-norm clip (None: no clipping).
    log_interval : Vector steps between two rows of training statistics.
    """

    ALGO: ClassVar[str] = NAME

    learning_rate: float = 5e-4
    value_learning_rate: float = 1e-3
    max_grad_norm: float | None = 1.0
    log_interval: int = 100

    #: Old names of renamed fields, still read from config files and saved runs for one release.
    RENAMED_FIELDS: ClassVar[dict[str, str]] = {"critic_learning_rate": "value_learning_rate", "log_every": "log_interval"}

    def __post_init__(self):
        super().__post_init__()
        need = self.need
        need(self.value_learning_rate > 0, f"value_learning_rate must be positive, got {self.value_learning_rate}")
        need(self.max_grad_norm is None or self.max_grad_norm > 0,
             f"max_grad_norm must be positive or None, got {self.max_grad_norm}")
        need(self.log_interval >= 1, f"log_interval must be >= 1, got {self.log_interval}")


def build_model(config, info: tuple) -> ActorCritic:
    """The actor and critic networks of ``config`` for ``info = space_info(envs)``."""
    obs_dim, discrete, act_dim, _, _ = info[:5]
    return ActorCritic(obs_dim, discrete, act_dim, config.hidden, config.activation, critic=True,
                       ortho_init=config.ortho_init, log_std_init=config.log_std_init,
                       image=getattr(info, "image", None))


def td_errors(r_t, discount_t, v_tm1, v_t):
    """``delta = r_t + discount_t v_t - v_tm1`` with ``discount_t = gamma (1 - terminated)``."""
    return r_t + discount_t * v_t - v_tm1


def train(config: Config, run: Run | None = None, *, resume_state: dict | None = None, progress: bool = False,
          env_fn: Callable | None = None):
    """Train the one-step actor-critic; return the run's :class:`~bellmanrl.deep.run.TrainResult`."""
    run, step, envs, obs, info = start_training(config, run, resume_state, env_fn, NAME)
    obs_dim, discrete, _, low, high = info[:5]
    model = build_model(config, info)
    actor_params = list(model.actor.parameters()) + ([model.log_std] if not discrete else [])
    opt = torch.optim.Adam([{"params": actor_params, "lr": config.learning_rate},
                            {"params": list(model.critic.parameters()), "lr": config.value_learning_rate}],
                           foreach=True)
    gen = start_sampler(config.seed, resume_state, model, opt)

    def state_fn() -> dict:
        return training_state(model, opt, gen, step, info)

    N = config.n_envs
    tracker = EpisodeStats(N)
    params = list(model.parameters())
    run.start(config.total_timesteps, progress=progress, start_step=step)
    sums = torch.zeros(3)
    k = 0
    while step < config.total_timesteps and not run.should_stop:
        obs_t = torch.from_numpy(np.asarray(obs, dtype=np.float32).reshape(N, -1))
        with torch.no_grad():
            a, _ = model.sample(obs_t, gen)
        obs, r, term, trunc, info_ = envs.step(env_actions(a, discrete, low, high))
        step += N
        done = term | trunc
        real_next = np.asarray(obs, dtype=np.float32).reshape(N, -1)
        if done.any():
            real_next = real_next.copy()
            for i in np.flatnonzero(done):
                real_next[i] = np.asarray(info_["final_obs"][i], dtype=np.float32).reshape(-1)
        for ret, length in tracker.update(r, done):
            run.log_episode(step, ret, length)

        # one forward of the critic over s_t and s_{t+1}; V(s_{t+1}) is a fixed target
        v_both = model.value(torch.cat([obs_t, torch.from_numpy(real_next)]))
        v_tm1, v_t = v_both[:N], v_both[N:].detach()
        discount_t = torch.from_numpy((config.gamma * (1.0 - term)).astype(np.float32))
        delta = td_errors(torch.from_numpy(r.astype(np.float32)), discount_t, v_tm1, v_t)
        logp, entropy = model.log_prob_entropy(obs_t, a)
        critic_loss = 0.5 * delta.pow(2).mean()
        actor_loss = -(delta.detach() * logp).mean() - config.ent_coef * entropy.mean()
        loss = actor_loss + critic_loss
        opt.zero_grad(set_to_none=True)
        loss.backward()
        if config.max_grad_norm is not None:
            torch.nn.utils.clip_grad_norm_(params, config.max_grad_norm, foreach=True)
        opt.step()
        if not run.check_finite(step, float(loss.detach())):  # before any checkpoint can hold NaNs
            break
        sums += torch.stack([actor_loss.detach(), critic_loss.detach(), entropy.detach().mean()])
        k += 1
        if k == config.log_interval:
            s = (sums / k).tolist()
            # Stable-Baselines3's names (actor_loss and critic_loss as its SAC logs them)
            run.log_scalars(step, {"loss": s[0] + s[1], "actor_loss": s[0], "critic_loss": s[1], "entropy_loss": -s[2]})
            sums.zero_()
            k = 0
        run.maybe_checkpoint(step, state_fn)
    envs.close()
    return run.finish(step, state_fn)


def make_policy(checkpoint_state: dict, config: Config):
    """``act(obs_batch, deterministic) -> actions`` from a checkpoint, for evaluate and record."""
    return policy_from_checkpoint(build_model, checkpoint_state, config)
