"""REINFORCE: the Monte-Carlo policy gradient (Williams 1992; Sutton & Barto 2018, sec. 13.3-13.4).

Reads top to bottom: the config, the network, the loop. Each update samples
``batch_episodes`` complete episodes with the current policy (on ``n_envs`` vectorized
environments, all reset at the start of the batch so that every episode is on-policy), then
makes one gradient step on ``-mean_t (G_t - b_t) log pi(a_t|s_t)``, where

* ``G_t`` is the whole-trajectory return ``G_0`` (``returns = "total"``, eq. 13.6 as first
  written) or the reward-to-go ``sum_{k>=t} gamma^(k-t) r_k`` (``returns = "reward_to_go"``);
* ``b_t`` is the baseline: none, the running mean of past returns (``baseline = "mean"``, from
  previous batches only so it stays independent of the current actions), or a learned value
  network ``V(s_t)`` fitted to ``G_t`` by least squares (``baseline = "value"``: "REINFORCE with
  baseline", eq. 13.11);
* optionally the weights are normalized per batch (``normalize_advantage = true``); a normalized batch
  has its own mean subtracted, so the "mean" baseline then changes nothing (use it with
  ``normalize_advantage = false``).

Time limits: an episode cut by a time limit has a future the return did not see. With the
value baseline its reward-to-go bootstraps from ``V`` of the real last observation
(``G_t += gamma^(T-t) V(s_T)``); without a critic there is nothing to bootstrap from and the
truncated return is used as it is (a documented bias of pure Monte-Carlo). Terminated
episodes never bootstrap.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, ClassVar

import numpy as np
import torch

from bellmanrl.deep import policy_gradient_math as pgm
from bellmanrl.deep.envs import start_training
from bellmanrl.deep.networks import ActorCritic, env_actions
from bellmanrl.deep.pg_checkpoint import policy_from_checkpoint, start_sampler, training_state
from bellmanrl.deep.pg_config import PGConfig
from bellmanrl.deep.run import Run

NAME = "reinforce"


@dataclass(frozen=True)
class Config(PGConfig):
    """Hyperparameters of REINFORCE (no rl-baselines3-zoo entry exists; these are ours).

    Attributes
    ----------
    batch_episodes : Complete episodes per gradient step.
    returns : Weight of log pi: "reward_to_go" or "total" (the whole-trajectory return).
    baseline : "none", "mean" (running mean of past returns) or "value" (learned V(s)).
    baseline_decay : Decay of the running-mean baseline (b <- decay b + (1 - decay) mean G).
    normalize_advantage : Normalize the weights G - b over each batch.
    learning_rate : Adam learning rate of the policy.
    value_learning_rate : Adam learning rate of the value baseline.
    max_grad_norm : Global gradient-norm clip (None: no clipping).
    """

    ALGO: ClassVar[str] = NAME

    batch_episodes: int = 8
    returns: str = "reward_to_go"
    baseline: str = "value"
    baseline_decay: float = 0.9
    normalize_advantage: bool = True
    learning_rate: float = 3e-3
    value_learning_rate: float = 1e-2
    max_grad_norm: float | None = None

    #: Old names of renamed fields, still read from config files and saved runs for one release.
    RENAMED_FIELDS: ClassVar[dict[str, str]] = {"normalize": "normalize_advantage"}

    def __post_init__(self):
        super().__post_init__()
        need = self.need
        need(self.batch_episodes >= 1, f"batch_episodes must be >= 1, got {self.batch_episodes}")
        need(self.returns in ("reward_to_go", "total"),
             f"returns must be 'reward_to_go' or 'total', got {self.returns!r}")
        need(self.baseline in ("none", "mean", "value"),
             f"baseline must be 'none', 'mean' or 'value', got {self.baseline!r}")
        need(0.0 <= self.baseline_decay < 1.0, f"baseline_decay must lie in [0, 1), got {self.baseline_decay}")
        need(self.value_learning_rate > 0, f"value_learning_rate must be positive, got {self.value_learning_rate}")
        need(self.max_grad_norm is None or self.max_grad_norm > 0,
             f"max_grad_norm must be positive or None, got {self.max_grad_norm}")


def build_model(config, info: tuple) -> ActorCritic:
    """Policy network (plus a value network with ``baseline = "value"``) for ``info = space_info(envs)``."""
    obs_dim, discrete, act_dim, _, _ = info[:5]
    return ActorCritic(obs_dim, discrete, act_dim, config.hidden, config.activation,
                       critic=config.baseline == "value", ortho_init=config.ortho_init,
                       log_std_init=config.log_std_init, image=getattr(info, "image", None))


def episode_weights(rewards: np.ndarray, gamma: float, returns: str, bootstrap: float = 0.0) -> np.ndarray:
    """The Monte-Carlo weights ``G_t`` of one episode: reward-to-go or the whole return ``G_0``.

    ``bootstrap`` is ``V`` of the real last observation of a truncated episode (0 otherwise);
    it adds ``gamma^(T-t) V(s_T)`` to each reward-to-go.
    """
    T = len(rewards)
    term = np.zeros(T)
    trunc = np.zeros(T)
    trunc[-1] = 1.0
    v_next = np.zeros(T)
    v_next[-1] = bootstrap
    g = pgm.discounted_returns(rewards, term, trunc, v_next, gamma)
    return g if returns == "reward_to_go" else np.full(T, g[0])


def collect_episodes(envs, model: ActorCritic, n_episodes: int, obs: np.ndarray, gen: torch.Generator,
                     low=None, high=None):
    """Run ``envs`` (freshly reset, first observation ``obs``) until ``n_episodes`` complete episodes.

    Every env keeps starting episodes while fewer than ``n_episodes`` have been started; an env
    whose episode would exceed the quota idles (its steps are not used). Returns
    ``(episodes, steps_taken)``; each episode is ``(obs (T, d), actions (T, ...), rewards (T,),
    truncated: bool, final_obs (d,))`` in the order they finished.
    """
    N = obs.shape[0]
    started = min(N, n_episodes)
    active = np.arange(N) < started
    traj = [([], [], []) for _ in range(N)]
    episodes = []
    steps = 0
    with torch.no_grad():
        while len(episodes) < n_episodes:
            obs_t = torch.from_numpy(np.asarray(obs, dtype=np.float32).reshape(N, -1))
            a, _ = model.sample(obs_t, gen)
            nxt, r, term, trunc, info = envs.step(env_actions(a, model.discrete, low, high))
            steps += int(active.sum())
            for i in np.flatnonzero(active):
                o, acts, rews = traj[i]
                o.append(obs_t[i])
                acts.append(a[i])
                rews.append(float(r[i]))
                if term[i] or trunc[i]:
                    final = np.asarray(info["final_obs"][i], dtype=np.float32).reshape(-1)
                    episodes.append((torch.stack(o), torch.stack(acts), np.asarray(rews),
                                     bool(trunc[i] and not term[i]), final))
                    traj[i] = ([], [], [])
                    if started < n_episodes:
                        started += 1  # the autoreset episode of env i is on-policy too: keep it
                    else:
                        active[i] = False
            obs = nxt
    return episodes, steps


def train(config: Config, run: Run | None = None, *, resume_state: dict | None = None, progress: bool = False,
          env_fn: Callable | None = None):
    """Train REINFORCE; return the run's :class:`~bellmanrl.deep.run.TrainResult`."""
    from bellmanrl.deep import envs as _envs

    run, step, envs, _, info = start_training(config, run, resume_state, env_fn, NAME)
    _, discrete, _, low, high = info[:5]
    model = build_model(config, info)
    groups = [{"params": list(model.actor.parameters()) + ([model.log_std] if not discrete else []),
               "lr": config.learning_rate}]
    if model.critic is not None:
        groups.append({"params": list(model.critic.parameters()), "lr": config.value_learning_rate})
    opt = torch.optim.Adam(groups, foreach=True)
    gen = start_sampler(config.seed, resume_state, model, opt)
    mean_baseline = [0.0, 0]  # running mean of returns, and how many batches it has seen
    if resume_state:
        mean_baseline = [float(resume_state["mean_baseline"]), int(resume_state["baseline_batches"])]

    def state_fn() -> dict:
        return {**training_state(model, opt, gen, step, info),
                "mean_baseline": mean_baseline[0], "baseline_batches": mean_baseline[1]}

    params = list(model.parameters())
    run.start(config.total_timesteps, progress=progress, start_step=step)
    while step < config.total_timesteps and not run.should_stop:
        # a fresh start for every batch (all its episodes come from this policy), seeded by
        # (seed, step) so that a resumed run draws the same episodes as an uninterrupted one
        obs = _envs.reset(envs, _envs.episode_seed(config.seed, step))
        episodes, n = collect_episodes(envs, model, config.batch_episodes, obs, gen, low, high)
        step += n
        for e in episodes:
            run.log_episode(step, e[2].sum(), len(e[2]))

        b_obs = torch.cat([e[0] for e in episodes])
        b_act = torch.cat([e[1] for e in episodes])
        with torch.no_grad():
            boots = [float(model.value(torch.from_numpy(e[4]).unsqueeze(0))) if (e[3] and model.critic is not None)
                     else 0.0 for e in episodes]
        g = np.concatenate([episode_weights(e[2], config.gamma, config.returns, b) for e, b in zip(episodes, boots)])
        g_t = torch.from_numpy(g.astype(np.float32))
        if config.baseline == "value":
            v = model.value(b_obs)
            weights = g_t - v.detach()
            v_loss = pgm.clipped_value_loss(v, g_t)
        else:
            b = mean_baseline[0] if (config.baseline == "mean" and mean_baseline[1] > 0) else 0.0
            weights = g_t - b
            v_loss = torch.zeros(())
            if config.baseline == "mean":
                m = float(g.mean())
                mean_baseline[0] = m if mean_baseline[1] == 0 else \
                    config.baseline_decay * mean_baseline[0] + (1 - config.baseline_decay) * m
                mean_baseline[1] += 1
        if config.normalize_advantage:
            weights = pgm.normalize(weights)
        logp, entropy = model.log_prob_entropy(b_obs, b_act)
        pg_loss = -(weights * logp).mean()
        ent = entropy.mean()
        loss = pg_loss + v_loss - config.ent_coef * ent
        opt.zero_grad(set_to_none=True)
        loss.backward()
        if config.max_grad_norm is not None:
            torch.nn.utils.clip_grad_norm_(params, config.max_grad_norm, foreach=True)
        opt.step()
        loss_value = float(loss.detach())
        run.log_scalars(step, {"loss": loss_value, "policy_loss": float(pg_loss.detach()),  # Stable-Baselines3's names
                               "value_loss": float(v_loss.detach()), "entropy_loss": -float(ent.detach())})
        if not run.check_finite(step, loss_value):
            break
        run.maybe_checkpoint(step, state_fn)
    envs.close()
    return run.finish(step, state_fn)


def make_policy(checkpoint_state: dict, config: Config):
    """``act(obs_batch, deterministic) -> actions`` from a checkpoint, for evaluate and record."""
    return policy_from_checkpoint(build_model, checkpoint_state, config)
