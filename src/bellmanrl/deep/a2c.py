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
from bellmanrl.deep.mlp_backprop import plain_mlp
from bellmanrl.deep.pg_config import PGConfig
from bellmanrl.deep.seeds import check_seed_configs
from bellmanrl.deep.rollout import Rollout, collect_rollout, collect_seed_rollouts
from bellmanrl.deep.seed_batch import SeedBatch, plain_mlp_batchable, probe_info
from bellmanrl.deep.stacked import StackedRMSprop, stacked_mlp
from bellmanrl.deep.stacked_pg import stacked_actor_critic_grads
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
    share_features_extractor : Images: one Nature CNN feeds the policy and value heads (SB3's CnnPolicy); false: one CNN each.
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
    share_features_extractor: bool = True

    #: Old names of renamed fields, still read from config files and saved runs for one release.
    RENAMED_FIELDS: ClassVar[dict[str, str]] = {"nstep": "n_step"}
    #: Fields added later, with the value runs saved before them trained with (one CNN per head).
    ADDED_FIELDS: ClassVar[dict[str, object]] = {"share_features_extractor": False}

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
        need(isinstance(self.share_features_extractor, bool),
             f"share_features_extractor must be true or false, got {self.share_features_extractor!r}")


def build_model(config, info: tuple) -> ActorCritic:
    """The actor-critic network of ``config`` for ``info = space_info(envs)``."""
    obs_dim, discrete, act_dim, _, _ = info[:5]
    return ActorCritic(obs_dim, discrete, act_dim, config.hidden, config.activation, critic=True,
                       ortho_init=config.ortho_init, log_std_init=config.log_std_init,
                       image=getattr(info, "image", None), share_features_extractor=config.share_features_extractor)


def _optimizer(config, params) -> torch.optim.Optimizer:
    if config.optimizer == "rmsprop":
        return torch.optim.RMSprop(params, lr=config.learning_rate, alpha=0.99, eps=config.optimizer_eps,
                                   foreach=True)
    return torch.optim.Adam(params, lr=config.learning_rate, eps=config.optimizer_eps, foreach=True)


def a2c_loss(model: ActorCritic, obs, actions, advantages, returns, vf_coef: float, ent_coef: float):
    """A2C's loss ``-mean(A log pi(a|s)) + vf_coef * mean((V - R)^2) - ent_coef * mean(entropy)``;
    return ``(loss, policy_loss, value_loss, entropy)``, with autograd.

    One :meth:`~bellmanrl.deep.networks.ActorCritic.evaluate_actions` gives the log-probabilities
    and the values, so a CNN shared by the two heads runs once and the value loss trains it too.
    """
    logp, entropy, values = model.evaluate_actions(obs, actions)
    pg_loss = -(advantages * logp).mean()
    v_loss = pgm.clipped_value_loss(values, returns)
    ent = entropy.mean()
    return pg_loss + vf_coef * v_loss - ent_coef * ent, pg_loss, v_loss, ent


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

        loss, pg_loss, v_loss, ent = a2c_loss(model, b_obs, b_act, b_adv, b_ret, config.vf_coef, config.ent_coef)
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


# --------------------------------------------------------------------------- K seeds at once


def batchable(config: Config, model: ActorCritic) -> bool:
    """Whether :func:`train_seeds` stacks ``config``'s seeds: plain tanh/relu MLPs (vector
    observations) and RMSprop. Anything else (a CNN, Adam) runs the seeds one after the other."""
    return config.optimizer == "rmsprop" and plain_mlp_batchable(model)


def train_seeds(configs: list[Config], runs: list[Run], *, resume_states: list[dict | None] | None = None,
                progress: bool = False, env_fn: Callable | None = None) -> list:
    """Train one A2C agent per config (identical but for ``seed``) together; one TrainResult a seed.

    As :func:`bellmanrl.deep.ppo.train_seeds`: each seed is the run :func:`train` makes for its
    config (its own envs, network, RMSprop state clipped to its own gradient norm, generator,
    advantage normalization and run folder; its checkpoint is a single run's, RMSprop state in
    ``torch.optim.RMSprop``'s format), and only the arithmetic is stacked. The gradient is
    written out (:func:`~bellmanrl.deep.stacked_pg.stacked_actor_critic_grads`, the policy loss
    ``-A log pi`` giving ``dL/dlog pi = -A / B``) where :func:`train` uses autograd, so a seed's
    run equals its single run up to float32 rounding: a statistically equivalent run, not the
    identical one. A seed whose loss goes non-finite stops alone. Configurations not covered
    (:func:`batchable`) fall back to :func:`train` seed after seed.
    """
    resume_states = check_seed_configs(configs, runs, resume_states)
    c0 = configs[0]
    if not batchable(c0, build_model(c0, probe_info(c0, env_fn))):
        return [train(c, r, resume_state=s, progress=progress, env_fn=env_fn)
                for c, r, s in zip(configs, runs, resume_states)]
    sb = SeedBatch(configs, runs, resume_states, build_model, env_fn)
    K, N, T = sb.K, sb.N, c0.n_steps
    obs_dim, discrete, act_dim, low, high = sb.info[:5]
    opt = StackedRMSprop(sb.params, c0.learning_rate, alpha=0.99, eps=c0.optimizer_eps)
    sb.restore([opt.row(k, _optimizer(c0, sb.models[k].parameters())) for k in range(K)])
    actor = stacked_mlp(sb.params, plain_mlp(sb.models[0].actor))
    critic = stacked_mlp(sb.params, plain_mlp(sb.models[0].critic))
    log_std = None if discrete else sb.params.stacked(sb.models[0].log_std)
    n_batch = T * N
    n_updates = np.zeros(K, dtype=np.int64)  # counted from this start, as train counts them
    sb.start(progress)
    while sb.active.any():
        collect_seed_rollouts(sb.seed_envs, sb.models, actor, critic, None if discrete else log_std[0], sb.buf,
                              sb.obs, sb.gens, sb.tracker, sb.runs, sb.steps, sb.active, low, high)
        live = sb.live()
        if c0.lr_schedule == "linear":
            opt.lr[:] = [pgm.linear_schedule(c0.learning_rate, 0.0, s / c0.total_timesteps) for s in sb.steps]
        buf = sb.buf
        values = buf.values.numpy()
        if c0.returns == "gae":  # column by column: each seed's own envs
            adv, ret = pgm.gae(buf.rewards, values, buf.next_values(), buf.terminated, buf.truncated,
                               c0.gamma, c0.gae_lambda)
        else:
            ret = pgm.n_step_returns(buf.rewards, buf.terminated, buf.truncated, buf.next_values(),
                                     c0.gamma, c0.n_step)
            adv = ret - values
        b_obs, b_act = sb.seed_major(buf.obs), sb.seed_major(buf.actions)
        b_adv = torch.from_numpy(sb.seed_major(adv).astype(np.float32))
        b_ret = torch.from_numpy(sb.seed_major(ret).astype(np.float32))
        if c0.normalize_advantage:
            for k in live:
                b_adv[k] = pgm.normalize(b_adv[k])

        def surrogate(logp):
            return b_adv * (-1.0 / n_batch), lambda: -(b_adv * logp).mean(1)

        _, loss, pg_loss, v_loss, ent = stacked_actor_critic_grads(discrete, actor, critic, log_std, b_obs, b_act,
                                                                   b_ret, c0.vf_coef, c0.ent_coef, surrogate,
                                                                   want_loss=True)
        opt.step(c0.max_grad_norm, sb.active)
        n_updates[live] += 1
        losses, pg, vl, en = (x.tolist() for x in (loss, pg_loss, v_loss, ent))
        v_seed, r_seed = sb.seed_major(values), sb.seed_major(ret)
        for k in live:
            if n_updates[k] % 20 == 0 or not np.isfinite(losses[k]):
                # Stable-Baselines3's names; entropy_loss is minus the entropy, one update per rollout
                sb.runs[k].log_scalars(int(sb.steps[k]), {
                    "loss": losses[k], "policy_loss": pg[k], "value_loss": vl[k], "entropy_loss": -en[k],
                    "explained_variance": pgm.explained_variance(v_seed[k], r_seed[k]),
                    "learning_rate": float(opt.lr[k]), "n_updates": int(sb.steps[k]) // n_batch,
                    **({} if discrete else {"std": float(log_std[0][k].exp().mean())})})
            sb.after_update(k, losses[k])
    return sb.results
