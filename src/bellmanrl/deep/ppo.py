"""Proximal policy optimization with the clipped surrogate (Schulman et al. 2017).

Reads top to bottom: the config, the network (:class:`~bellmanrl.deep.networks.ActorCritic`),
the loop. Each iteration collects ``n_steps`` steps from ``n_envs`` vectorized environments,
computes GAE advantages (truncated episodes bootstrap from ``V`` of their real last
observation, terminated ones do not), then runs ``n_epochs`` passes of shuffled minibatches
of the loss ``ppo_clip_loss + vf_coef * value_loss - ent_coef * entropy`` with gradient-norm
clipping. Learning rate and clip range can be annealed linearly to zero, as rl-baselines3-zoo's
``lin_`` schedules do (progress measured after each rollout, like Stable-Baselines3).

Speed: actions are sampled in torch and stepped in NumPy without copies beyond the
rollout buffer; the critic values of a rollout are computed in one batched pass after it;
advantages are computed once per rollout in NumPy. The gradient of the loss is written out
(:func:`loss_and_grads`, checked against autograd in ``tests/test_deep_pg_ppo.py``) for the
plain MLPs used here, which halves the cost of a gradient step against building and walking
an autograd graph; ``hand_gradients = false`` (or value clipping) uses autograd. Every
parameter is a view of one flat buffer, so gradient clipping and Adam are one compiled call
(:mod:`bellmanrl.deep.flat`); torch threads are set deliberately (1 by default).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, ClassVar

import numpy as np
import torch

from bellmanrl.deep import policy_gradient_math as pgm
from bellmanrl.deep.flat import FlatAdam, FlatParams
from bellmanrl.deep.envs import EpisodeStats, make_envs, space_info
from bellmanrl.deep.mlp_backprop import _set_grad, mlp_backward, mlp_forward, plain_mlp
from bellmanrl.deep.networks import LOG_SQRT_2PI, ActorCritic
from bellmanrl.deep.pg_checkpoint import policy_from_checkpoint, restore_training, training_state
from bellmanrl.deep.pg_config import PGConfig
from bellmanrl.deep.seeds import check_seed_configs
from bellmanrl.deep.rollout import Rollout, collect_rollout, collect_seed_rollouts
from bellmanrl.deep.seed_batch import SeedBatch, probe_info
from bellmanrl.deep.stacked import StackedAdam, stacked_mlp
from bellmanrl.deep.stacked_pg import stacked_actor_critic_grads
from bellmanrl.deep.run import Run, set_torch_threads

NAME = "ppo"


@dataclass(frozen=True)
class Config(PGConfig):
    """Hyperparameters of PPO; the defaults are rl-baselines3-zoo's CartPole-v1 values.

    Attributes
    ----------
    n_steps : Steps per environment per rollout (rollout size = n_envs * n_steps).
    batch_size : Minibatch size of the gradient steps.
    n_epochs : Passes over each rollout.
    gae_lambda : GAE parameter lambda.
    gamma : Discount factor (rl-baselines3-zoo's 0.98).
    learning_rate : Initial Adam learning rate.
    lr_schedule : "constant" or "linear" (anneal to 0 over total_timesteps).
    clip_range : Initial clip epsilon of the surrogate.
    clip_schedule : "constant" or "linear" (anneal to 0).
    clip_range_vf : Clip of the value update around the old values (None: no clipping).
    vf_coef : Weight of the value loss.
    max_grad_norm : Global gradient-norm clip.
    normalize_advantage : Normalize advantages per minibatch.
    target_kl : Stop the epochs of an update early when the approximate KL exceeds 1.5x this (None: never).
    optimizer_eps : Adam epsilon (SB3 uses 1e-5 for PPO).
    hand_gradients : Compute the loss gradient by the written-out chain rule (same numbers, faster) instead of autograd.
    share_features_extractor : Images: one Nature CNN feeds the policy and value heads (SB3's CnnPolicy); false: one CNN each.
    """

    ALGO: ClassVar[str] = NAME

    n_steps: int = 32
    batch_size: int = 256
    n_epochs: int = 20
    gamma: float = 0.98
    gae_lambda: float = 0.8
    lr_schedule: str = "linear"
    clip_range: float = 0.2
    clip_schedule: str = "linear"
    clip_range_vf: float | None = None
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    normalize_advantage: bool = True
    target_kl: float | None = None
    optimizer_eps: float = 1e-5
    hand_gradients: bool = True
    share_features_extractor: bool = True

    #: Old names of renamed fields, still read from config files and saved runs for one release.
    RENAMED_FIELDS: ClassVar[dict[str, str]] = {"adam_eps": "optimizer_eps"}
    #: Fields added later, with the value runs saved before them trained with (one CNN per head).
    ADDED_FIELDS: ClassVar[dict[str, object]] = {"share_features_extractor": False}

    def __post_init__(self):
        super().__post_init__()
        need = self.need
        need(self.n_steps >= 1, f"n_steps must be >= 1, got {self.n_steps}")
        need(1 <= self.batch_size <= self.n_steps * self.n_envs,
             f"batch_size must lie in [1, n_envs * n_steps = {self.n_steps * self.n_envs}], got {self.batch_size}")
        need(self.n_epochs >= 1, f"n_epochs must be >= 1, got {self.n_epochs}")
        need(0.0 <= self.gae_lambda <= 1.0, f"gae_lambda must lie in [0, 1], got {self.gae_lambda}")
        need(self.clip_range > 0, f"clip_range must be positive, got {self.clip_range}")
        for name in ("lr_schedule", "clip_schedule"):
            need(getattr(self, name) in ("constant", "linear"),
                 f"{name} must be 'constant' or 'linear', got {getattr(self, name)!r}")
        need(self.max_grad_norm > 0, f"max_grad_norm must be positive, got {self.max_grad_norm}")
        need(isinstance(self.share_features_extractor, bool),
             f"share_features_extractor must be true or false, got {self.share_features_extractor!r}")


def build_model(config, envs_or_info) -> ActorCritic:
    """The actor-critic network of ``config`` for the spaces of a vector env (or its ``space_info``)."""
    info = envs_or_info if isinstance(envs_or_info, tuple) else space_info(envs_or_info)
    obs_dim, discrete, act_dim, _, _ = info[:5]
    return ActorCritic(obs_dim, discrete, act_dim, config.hidden, config.activation, critic=True,
                       ortho_init=config.ortho_init, log_std_init=config.log_std_init,
                       image=getattr(info, "image", None), share_features_extractor=config.share_features_extractor)


def hand_gradient_layers(model: ActorCritic, config) -> tuple | None:
    """The layers for :func:`loss_and_grads` when it applies (plain tanh/relu MLPs, no value
    clipping, no shared CNN); None means: use autograd."""
    if config.clip_range_vf is not None or model.trunk is not None:
        return None
    actor, critic = plain_mlp(model.actor), plain_mlp(model.critic)
    return None if actor is None or critic is None else (actor, critic)


@torch.no_grad()
def loss_and_grads(model: ActorCritic, layers: tuple, obs, actions, old_log_prob, advantages, returns,
                   clip: float, vf_coef: float, ent_coef: float, onehot=None, want_loss: bool = False):
    """Set ``.grad`` of every parameter to the gradient of PPO's loss, by hand; return ``log pi(a|s)``.

    The loss is ``ppo_clip_loss + vf_coef * mean((V - R)^2) - ent_coef * mean(entropy)``, exactly
    what the autograd path minimizes (``tests/test_deep_pg_ppo.py`` checks the gradients against
    autograd). Writing the chain rule out avoids building and walking an autograd graph, which
    is most of the cost of a step on CartPole-sized networks:

    * surrogate: ``dL/dlog pi = -A rho [rho A <= clip(rho) A] / B`` (the ``min`` passes the
      gradient only where the unclipped term is the smaller one);
    * the policy head and its entropy: :func:`~bellmanrl.deep.policy_gradient_math.policy_head_grads`;
    * value: ``dL/dV = 2 vf_coef (V - R) / B``; then plain backprop through each MLP.

    With ``want_loss`` it returns ``(log_prob, loss, policy_loss, value_loss, entropy)`` too.
    """
    actor, critic = layers
    B = obs.shape[0]
    out, a_in = mlp_forward(actor, obs)
    v, c_in = mlp_forward(critic, obs)
    v = v.squeeze(-1)
    log_std = None if model.discrete else model.log_std
    logp, aux = pgm.policy_log_prob(out, actions, log_std)
    ratio = torch.exp(logp - old_log_prob)
    surr1 = ratio * advantages
    surr2 = torch.clamp(ratio, 1.0 - clip, 1.0 + clip) * advantages
    g_logp = (surr1 * (surr1 <= surr2)).mul_(-1.0 / B)
    g_out, g_log_std, ent_each = pgm.policy_head_grads(aux, actions, g_logp, ent_coef, log_std, onehot, want_loss)
    if g_log_std is not None:
        _set_grad(model.log_std, g_log_std)
    mlp_backward(actor, a_in, g_out)
    err = v - returns
    mlp_backward(critic, c_in, (err * (2.0 * vf_coef / B)).unsqueeze(1))
    if not want_loss:
        return logp
    pg_loss = -torch.min(surr1, surr2).mean()
    v_loss = (err * err).mean()
    ent = ent_each.mean()
    return logp, pg_loss + vf_coef * v_loss - ent_coef * ent, pg_loss, v_loss, ent


def autograd_loss(model: ActorCritic, obs, actions, old_log_prob, old_values, advantages, returns, clip: float,
                  config: Config, entropy: bool = True):
    """PPO's loss ``ppo_clip_loss + vf_coef * value_loss - ent_coef * entropy`` with autograd;
    return ``(log_prob, loss, policy_loss, value_loss, entropy)``.

    One :meth:`~bellmanrl.deep.networks.ActorCritic.evaluate_actions` gives the log-probabilities
    and the values, so a CNN shared by the two heads runs once and the value loss trains it too
    (SB3's ``CnnPolicy``). ``entropy=False`` skips the entropy where ``ent_coef`` is 0 (it is
    then returned as None): the loss of the epochs that are not logged does not need it.
    """
    logp, ent_each, values = model.evaluate_actions(obs, actions, entropy=entropy or config.ent_coef != 0.0)
    pg_loss = pgm.ppo_clip_loss(logp, old_log_prob, advantages, clip)
    v_loss = pgm.clipped_value_loss(values, returns, old_values, config.clip_range_vf)
    loss = pg_loss + config.vf_coef * v_loss
    ent = None if ent_each is None else ent_each.mean()
    if config.ent_coef != 0.0:
        loss = loss - config.ent_coef * ent
    return logp, loss, pg_loss, v_loss, ent


def train(config: Config, run: Run | None = None, *, resume_state: dict | None = None, progress: bool = False,
          env_fn: Callable | None = None):
    """Train PPO; return the run's :class:`~bellmanrl.deep.run.TrainResult`."""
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
    flat = FlatParams(model)  # every parameter a view of one buffer: clip + Adam are one compiled call
    opt = FlatAdam(flat, config.learning_rate, eps=config.optimizer_eps)
    gen = torch.Generator().manual_seed(config.seed)
    if resume_state:
        restore_training(resume_state, model, opt, gen)

    def state_fn() -> dict:
        return training_state(model, opt, gen, step, info)

    T, N = config.n_steps, config.n_envs
    buf = Rollout.empty(T, N, obs_dim, discrete, act_dim)
    tracker = EpisodeStats(N)
    n_batch = T * N
    run.start(config.total_timesteps, progress=progress, start_step=step)
    hand = hand_gradient_layers(model, config) if config.hand_gradients else None
    while step < config.total_timesteps and not run.should_stop:
        obs, step = collect_rollout(envs, model, buf, obs, gen, tracker, run, step, low, high)
        progress_done = step / config.total_timesteps  # SB3's 1 - progress_remaining
        lr = pgm.linear_schedule(config.learning_rate, 0.0, progress_done) if config.lr_schedule == "linear" \
            else config.learning_rate
        clip = pgm.linear_schedule(config.clip_range, 0.0, progress_done) if config.clip_schedule == "linear" \
            else config.clip_range
        opt.lr = lr

        adv, ret = pgm.gae(buf.rewards, buf.values.numpy(), buf.next_values(), buf.terminated, buf.truncated,
                           config.gamma, config.gae_lambda)
        b_obs = buf.obs.reshape(n_batch, obs_dim)
        b_act = buf.actions.reshape((n_batch,) if discrete else (n_batch, act_dim))
        b_logp = buf.log_probs.reshape(n_batch)
        b_val = buf.values.reshape(n_batch)
        b_adv = torch.from_numpy(adv.reshape(n_batch).astype(np.float32))
        b_ret = torch.from_numpy(ret.reshape(n_batch).astype(np.float32))

        whole = config.batch_size >= n_batch  # one minibatch = the rollout: no shuffling or indexing needed
        if config.normalize_advantage and whole:
            b_adv = pgm.normalize(b_adv)  # per-minibatch normalization, done once
        b_onehot = None
        if hand is not None and discrete:
            b_onehot = torch.zeros(n_batch, act_dim).scatter_(1, b_act.unsqueeze(1), 1.0)
        stats = torch.zeros(5)  # loss, policy loss, value loss, entropy, clip fraction (last epoch)
        n_mb = 0
        approx_kl = 0.0
        clip_eff = max(clip, 1e-8)  # a clip annealed to exactly 0 still defines the loss
        use_ent = config.ent_coef != 0.0
        for epoch in range(config.n_epochs):
            last_epoch = epoch == config.n_epochs - 1
            perm = None if whole else torch.randperm(n_batch, generator=gen)
            kls = []
            for start in range(0, n_batch, config.batch_size):
                if whole:  # the mean loss does not depend on the order of the samples
                    mb_obs, mb_act, mb_logp, mb_val, mb_adv, mb_ret = b_obs, b_act, b_logp, b_val, b_adv, b_ret
                    mb_onehot = b_onehot
                else:
                    idx = perm[start:start + config.batch_size]
                    mb_obs, mb_act, mb_logp, mb_val = b_obs[idx], b_act[idx], b_logp[idx], b_val[idx]
                    mb_adv, mb_ret = b_adv[idx], b_ret[idx]
                    mb_onehot = b_onehot[idx] if b_onehot is not None else None
                    if config.normalize_advantage and idx.numel() > 1:
                        mb_adv = pgm.normalize(mb_adv)
                if hand is not None:  # the same gradient as below, written out (see loss_and_grads)
                    res = loss_and_grads(model, hand, mb_obs, mb_act, mb_logp, mb_adv, mb_ret, clip_eff,
                                         config.vf_coef, config.ent_coef, mb_onehot, want_loss=last_epoch)
                    if last_epoch:
                        logp, loss, pg_loss, v_loss, ent = res
                    else:
                        logp = res
                else:
                    logp, loss, pg_loss, v_loss, ent = autograd_loss(model, mb_obs, mb_act, mb_logp, mb_val, mb_adv,
                                                                     mb_ret, clip_eff, config, use_ent or last_epoch)
                    flat.grad.zero_()
                    loss.backward()
                opt.step(config.max_grad_norm)
                if config.target_kl is not None or last_epoch:
                    with torch.no_grad():
                        log_ratio = logp - mb_logp
                        kls.append(((log_ratio.exp() - 1) - log_ratio).mean())
                        if last_epoch:
                            frac = ((log_ratio.exp() - 1.0).abs() > clip_eff).float().mean()
                            stats += torch.stack([loss.detach(), pg_loss.detach(), v_loss.detach(),
                                                  ent.detach(), frac])
                            n_mb += 1
            if kls:
                approx_kl = float(torch.stack(kls).mean())
            if config.target_kl is not None and approx_kl > 1.5 * config.target_kl:
                break  # early stop; the losses of this update are then not logged (NaN)
        s = (stats / n_mb).tolist() if n_mb else [float("nan")] * 4 + [0.0]
        # Stable-Baselines3's names; entropy_loss is minus the entropy, n_updates counts gradient steps
        run.log_scalars(step, {"loss": s[0], "policy_gradient_loss": s[1], "value_loss": s[2], "entropy_loss": -s[3],
                               "clip_fraction": s[4], "approx_kl": approx_kl,
                               "explained_variance": pgm.explained_variance(b_val, b_ret),
                               "learning_rate": lr, "clip_range": clip, "n_updates": opt.t,
                               **({} if model.discrete else {"std": float(model.log_std.detach().exp().mean())})})
        if not run.check_finite(step, s[0] if n_mb else approx_kl):
            break
        run.maybe_checkpoint(step, state_fn)
    envs.close()
    return run.finish(step, state_fn)


def make_policy(checkpoint_state: dict, config: Config):
    """``act(obs_batch, deterministic) -> actions`` from a checkpoint, for evaluate and record."""
    return policy_from_checkpoint(build_model, checkpoint_state, config)


# --------------------------------------------------------------------------- K seeds at once


def stacked_loss_and_grads(discrete: bool, actor: tuple, critic: tuple, log_std, obs, actions, old_log_prob,
                           advantages, returns, clip, vf_coef: float, ent_coef: float, onehot=None,
                           want_loss: bool = False):
    """:func:`loss_and_grads` for K seeds at once: every tensor has a leading seed axis.

    The clipped surrogate's ``dL/dlog pi = -A rho [rho A <= clip(rho) A] / B`` per seed, with
    ``clip`` a float64 array ``[K]`` (each seed's clip range) and ``old_log_prob``,
    ``advantages`` ``[K, B]``; the rest is
    :func:`~bellmanrl.deep.stacked_pg.stacked_actor_critic_grads` (arguments and returns there).
    """
    B = obs.shape[1]
    lo = torch.from_numpy((1.0 - clip).astype(np.float32)).unsqueeze(1)  # rounded as a float clip is
    hi = torch.from_numpy((1.0 + clip).astype(np.float32)).unsqueeze(1)

    def surrogate(logp):
        ratio = torch.exp(logp - old_log_prob)
        surr1 = ratio * advantages
        surr2 = torch.clamp(ratio, lo, hi) * advantages
        return (surr1 * (surr1 <= surr2)).mul_(-1.0 / B), lambda: -torch.min(surr1, surr2).mean(1)

    return stacked_actor_critic_grads(discrete, actor, critic, log_std, obs, actions, returns, vf_coef, ent_coef,
                                      surrogate, onehot, want_loss)


def batchable(config: Config, model: ActorCritic) -> bool:
    """Whether :func:`train_seeds` batches ``config``'s seeds: plain MLPs (vector observations), the
    written-out gradient (``hand_gradients``, no value clipping) and no ``target_kl`` early stop.
    Anything else (a CNN, autograd, per-seed early stopping) runs the seeds one after the other."""
    return config.hand_gradients and config.target_kl is None and hand_gradient_layers(model, config) is not None


def train_seeds(configs: list[Config], runs: list[Run], *, resume_states: list[dict | None] | None = None,
                progress: bool = False, env_fn: Callable | None = None) -> list:
    """Train one PPO agent per config (identical but for ``seed``) together; one TrainResult a seed.

    Each seed is the run :func:`train` makes for its config: its own environments, network,
    Adam state (a row of one :class:`~bellmanrl.deep.stacked.StackedAdam`, clipped to its own
    gradient norm), generator (actions and minibatch order), advantage normalization and run
    folder (``runs[k]``: logs and checkpoints as a single run writes them, loadable by
    :func:`make_policy`, resumable here with ``resume_states[k]`` or by :func:`train`). Only the
    arithmetic is shared: the K networks act and learn in stacked batched products
    (:mod:`bellmanrl.deep.stacked`). A seed whose loss goes non-finite stops alone.

    The same random streams are drawn as by :func:`train`; the numbers differ from it by
    float32 rounding only (the stacked products and torch's tanh against the single path's
    GEMMs and compiled acting), so a seed's run is a statistically equivalent run, not the
    identical one (``tests/test_deep_pg_seeds.py``). Configurations the stacked path does not
    cover (:func:`batchable`) fall back to calling :func:`train` seed after seed.
    """
    resume_states = check_seed_configs(configs, runs, resume_states)
    c0 = configs[0]
    probe = build_model(c0, probe_info(c0, env_fn))
    if not batchable(c0, probe):
        return [train(c, r, resume_state=s, progress=progress, env_fn=env_fn)
                for c, r, s in zip(configs, runs, resume_states)]
    sb = SeedBatch(configs, runs, resume_states, build_model, env_fn)
    K, N, T = sb.K, sb.N, c0.n_steps
    obs_dim, discrete, act_dim, low, high = sb.info[:5]
    opt = StackedAdam(sb.params, c0.learning_rate, eps=c0.optimizer_eps)
    sb.restore([opt.row(k) for k in range(K)])
    actor = stacked_mlp(sb.params, plain_mlp(sb.models[0].actor))
    critic = stacked_mlp(sb.params, plain_mlp(sb.models[0].critic))
    log_std = None if discrete else sb.params.stacked(sb.models[0].log_std)
    n_batch = T * N
    whole = c0.batch_size >= n_batch
    seed_rows = torch.arange(K).unsqueeze(1)
    sb.start(progress)
    while sb.active.any():
        collect_seed_rollouts(sb.seed_envs, sb.models, actor, critic, None if discrete else log_std[0], sb.buf, sb.obs,
                              sb.gens, sb.tracker, sb.runs, sb.steps, sb.active, low, high)
        live = sb.live()
        done = sb.steps / c0.total_timesteps  # SB3's 1 - progress_remaining, per seed
        lr = np.array([pgm.linear_schedule(c0.learning_rate, 0.0, d) for d in done]) if c0.lr_schedule == "linear" \
            else np.full(K, c0.learning_rate)
        clip = np.array([pgm.linear_schedule(c0.clip_range, 0.0, d) for d in done]) if c0.clip_schedule == "linear" \
            else np.full(K, c0.clip_range)
        opt.lr[:] = lr
        clip_eff = np.maximum(clip, 1e-8)  # a clip annealed to exactly 0 still defines the loss
        clip_t = torch.from_numpy(clip_eff.astype(np.float32)).unsqueeze(1)

        buf = sb.buf
        adv, ret = pgm.gae(buf.rewards, buf.values.numpy(), buf.next_values(), buf.terminated, buf.truncated,
                           c0.gamma, c0.gae_lambda)  # column by column: each seed's own envs
        b_obs = sb.seed_major(buf.obs)
        b_act = sb.seed_major(buf.actions)
        b_logp = sb.seed_major(buf.log_probs)
        b_val = sb.seed_major(buf.values)
        b_adv = torch.from_numpy(sb.seed_major(adv).astype(np.float32))
        b_ret = torch.from_numpy(sb.seed_major(ret).astype(np.float32))
        if c0.normalize_advantage and whole:
            for k in live:
                b_adv[k] = pgm.normalize(b_adv[k])
        b_onehot = torch.zeros(K, n_batch, act_dim).scatter_(2, b_act.unsqueeze(2), 1.0) if discrete else None
        stats = torch.zeros(K, 5)
        n_mb = 0
        kls = []
        for epoch in range(c0.n_epochs):
            last_epoch = epoch == c0.n_epochs - 1
            if not whole:
                perm = torch.stack([torch.randperm(n_batch, generator=sb.gens[k]) if sb.active[k]
                                    else torch.arange(n_batch) for k in range(K)])
            for start in range(0, n_batch, c0.batch_size):
                if whole:
                    mb = (b_obs, b_act, b_logp, b_adv, b_ret, b_onehot)
                else:
                    idx = perm[:, start:start + c0.batch_size]
                    mb = tuple(None if x is None else x[seed_rows, idx]
                               for x in (b_obs, b_act, b_logp, b_adv, b_ret, b_onehot))
                    if c0.normalize_advantage and idx.shape[1] > 1:
                        for k in live:
                            mb[3][k] = pgm.normalize(mb[3][k])
                mb_obs, mb_act, mb_logp, mb_adv, mb_ret, mb_onehot = mb
                res = stacked_loss_and_grads(discrete, actor, critic, log_std, mb_obs, mb_act, mb_logp, mb_adv,
                                             mb_ret, clip_eff, c0.vf_coef, c0.ent_coef, mb_onehot,
                                             want_loss=last_epoch)
                opt.step(c0.max_grad_norm, sb.active)
                if last_epoch:
                    logp, loss, pg_loss, v_loss, ent = res
                    log_ratio = logp - mb_logp
                    kls.append(((log_ratio.exp() - 1) - log_ratio).mean(1))
                    frac = ((log_ratio.exp() - 1.0).abs() > clip_t).float().mean(1)
                    stats += torch.stack([loss, pg_loss, v_loss, ent, frac], 1)
                    n_mb += 1
        s = (stats / n_mb).tolist()
        approx_kl = torch.stack(kls).mean(0).tolist()
        for k in live:
            sk = s[k]
            sb.runs[k].log_scalars(int(sb.steps[k]), {
                "loss": sk[0], "policy_gradient_loss": sk[1], "value_loss": sk[2], "entropy_loss": -sk[3],
                "clip_fraction": sk[4], "approx_kl": approx_kl[k],
                "explained_variance": pgm.explained_variance(b_val[k], b_ret[k]),
                "learning_rate": float(lr[k]), "clip_range": float(clip[k]), "n_updates": int(opt.t[k]),
                **({} if discrete else {"std": float(log_std[0][k].exp().mean())})})
            sb.after_update(k, sk[0])
    return sb.results

