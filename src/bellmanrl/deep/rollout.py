"""On-policy rollouts of the policy-gradient family: ``T`` steps of ``N`` vectorized environments.

:class:`Rollout` holds them in preallocated tensors, with ``terminated`` and ``truncated`` kept
apart and the value of the real last observation of each truncated episode (``info["final_obs"]``
of SAME_STEP autoreset) stored for the bootstrap; :func:`collect_rollout` fills it under the
current policy (a plain MLP actor acts through compiled code, drawing from the same torch
generator), logging finished episodes through :class:`~bellmanrl.deep.envs.EpisodeStats`.
An Atari game's rewards are stored clipped and its lost lives as terminations
(:func:`bellmanrl.envs.atari.learning_signal`); the log gets the true game scores.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from numba import njit

from bellmanrl.deep.envs import EpisodeStats, final_obs
from bellmanrl.deep.mlp_backprop import compiled_mlp
from bellmanrl.deep.networks import LOG_SQRT_2PI, ActorCritic, env_actions
from bellmanrl.envs.atari import learning_signal


@dataclass
class Rollout:
    """``T`` steps of ``N`` environments, preallocated; ``[t, i]`` is env ``i`` at step ``t``.

    ``values[t] = V(s_t)``; ``final_values[t]`` is ``V`` of the real last observation where
    step ``t`` was truncated (0 elsewhere); ``last_values = V(s_T)`` of the observation after
    the rollout. :meth:`next_values` assembles ``V(s_{t+1})`` for the return functions.
    """

    obs: torch.Tensor
    actions: torch.Tensor
    log_probs: torch.Tensor
    rewards: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    values: torch.Tensor
    final_values: np.ndarray
    last_values: np.ndarray | None = None

    @classmethod
    def empty(cls, T: int, N: int, obs_dim: int, discrete: bool, act_dim: int) -> "Rollout":
        act_shape = (T, N) if discrete else (T, N, act_dim)
        return cls(
            obs=torch.zeros((T, N, obs_dim)),
            actions=torch.zeros(act_shape, dtype=torch.long if discrete else torch.float32),
            log_probs=torch.zeros((T, N)),
            rewards=np.zeros((T, N)),
            terminated=np.zeros((T, N)),
            truncated=np.zeros((T, N)),
            values=torch.zeros((T, N)),
            final_values=np.zeros((T, N)),
        )

    def next_values(self) -> np.ndarray:
        """``V(s_{t+1})`` per step: the next stored value, ``last_values`` after the last step,
        and the final observation's value where an episode was truncated."""
        v = self.values.numpy()
        nxt = np.empty_like(v, dtype=np.float64)
        nxt[:-1] = v[1:]
        nxt[-1] = self.last_values
        return np.where(self.truncated > 0, self.final_values, nxt)


@njit(cache=True, error_model="numpy")
def _gumbel_max(logits, u):  # pragma: no cover - compiled
    """Per row: ``a = argmax(log_softmax(logits) - log(-log(u)))`` and ``log pi(a)``, as :meth:`ActorCritic.sample`."""
    n, k = logits.shape
    actions = np.empty(n, dtype=np.int64)
    logp = np.empty(n, dtype=np.float32)
    for r in range(n):
        m = logits[r, 0]
        for j in range(1, k):
            m = max(m, logits[r, j])
        z = 0.0
        for j in range(k):
            z += math.exp(logits[r, j] - m)
        lse = m + math.log(z)
        best, arg = -math.inf, 0
        for j in range(k):
            v = (logits[r, j] - lse) - math.log(-math.log(max(u[r, j], 1e-20)))
            if v > best:
                best, arg = v, j
        actions[r] = arg
        logp[r] = logits[r, arg] - lse
    return actions, logp


def _draw(out: np.ndarray, noise: np.ndarray, discrete: bool, std=None, logp_const=None):
    """Actions and their log-probabilities from the actor's outputs and the drawn noise (rows on
    the last-but-one axis): Gumbel-max on uniforms (:func:`_gumbel_max`), or ``mu + sigma eps``
    with ``log pi = -eps^2 / 2 + logp_const`` on standard normals."""
    if discrete:
        a, logp = _gumbel_max(out.reshape(-1, out.shape[-1]), noise.reshape(-1, out.shape[-1]))
        return a.reshape(out.shape[:-1]), logp.reshape(out.shape[:-1])
    return out + std * noise, -0.5 * (noise * noise).sum(-1) + logp_const


def collect_rollout(envs, model: ActorCritic, buf: Rollout, obs: np.ndarray, generator: torch.Generator,
                    tracker: EpisodeStats, run, step: int, low=None, high=None) -> tuple[np.ndarray, int]:
    """Fill ``buf`` with ``T`` steps of ``envs`` under ``model``; return ``(next_obs, step)``.

    ``step`` counts environment steps over all envs (``N`` per vector step). Finished
    episodes are logged to ``run`` as ``tracker`` reports them. Each observation is copied into the
    buffer before the next step, so ``envs`` may run with ``copy = False`` (it then returns
    its own observation array, overwritten by every step). Only the policy runs per step; the
    critic values ``V(s_t)``, ``V(s_T)`` and those of the final observations of truncated
    episodes are computed afterwards in one batched forward pass (``V(s_t)`` comes with each
    action instead where a trunk shared by actor and critic has already computed its features).
    """
    T, N = buf.rewards.shape
    discrete = model.discrete
    lives = getattr(envs, "life_lost", None)
    finals: list[tuple[int, np.ndarray, np.ndarray]] = []  # (t, env indices, final observations)
    # A plain MLP actor acts through compiled code on NumPy views of its weights (built here,
    # per rollout, so the views always point at the current parameter storage); the random
    # draws still come from ``generator`` in the same shapes, so the streams are unchanged.
    fwd = compiled_mlp(model._plain_actor) if model._plain_actor is not None else None
    # A shared trunk (a CNN feeding both heads) gives V(s_t) with the action, for free: then
    # only V(s_T) and the final observations' values are left for the batched pass.
    shared = model.trunk is not None
    b_obs, b_act, b_logp = buf.obs.numpy(), buf.actions.numpy(), buf.log_probs.numpy()
    if not discrete:
        log_std = model.log_std.detach().numpy()
        std, logp_const = np.exp(log_std), float(-(log_std + LOG_SQRT_2PI).sum())
    with torch.no_grad():
        for t in range(T):
            obs_np = np.asarray(obs, dtype=np.float32).reshape(N, -1)
            if fwd is not None:
                out = fwd(obs_np)
                noise = (torch.rand if discrete else torch.randn)(out.shape, generator=generator).numpy()
                a_np, logp_np = _draw(out, noise, discrete, None if discrete else std, None if discrete else logp_const)
                b_obs[t] = obs_np
                b_act[t] = a_np
                b_logp[t] = logp_np
                env_a = a_np if discrete else np.clip(a_np, low, high)
            else:
                obs_t = torch.from_numpy(obs_np)
                if shared:
                    a, logp, buf.values[t] = model.sample_value(obs_t, generator)
                else:
                    a, logp = model.sample(obs_t, generator)
                buf.obs[t] = obs_t
                buf.actions[t] = a
                buf.log_probs[t] = logp
                env_a = env_actions(a, discrete, low, high)
            obs, r, term, trunc, info = envs.step(env_a)
            step += N
            # an Atari game: clipped rewards and lost lives terminal for learning, true ones logged
            buf.rewards[t], buf.terminated[t] = learning_signal(r, term, lives)
            buf.truncated[t] = trunc
            done = term | trunc
            if done.any():
                cut = trunc & ~term
                if cut.any():
                    finals.append((t, np.flatnonzero(cut), final_obs(info, cut, (-1,))))
            for ret, length in tracker.update(r, done):
                run.log_episode(step, ret, length)
        last = torch.from_numpy(np.asarray(obs, dtype=np.float32).reshape(N, -1))
        parts = ([] if shared else [buf.obs.reshape(T * N, -1)]) + [last] + [torch.from_numpy(f[2]) for f in finals]
        v = model.value(torch.cat(parts))
        k = 0 if shared else T * N
        if not shared:
            buf.values.copy_(v[:k].reshape(T, N))
        buf.last_values = v[k:k + N].numpy()
        buf.final_values[:] = 0.0
        k += N
        for t, idx, fo in finals:
            buf.final_values[t, idx] = v[k:k + len(idx)].numpy()
            k += len(idx)
    return obs, step


def seed_major(x, K: int):
    """``[T, K*N, ...]`` (time-major, seed ``k``'s envs in columns ``kN..kN+N-1``) to ``[K, T*N, ...]``.

    Row ``t*N + i`` of seed ``k`` is its env ``i`` at step ``t``, the order in which a
    single-seed rollout flattens its ``[T, N]`` buffer. Works on tensors and arrays (a copy).
    """
    T, KN = x.shape[:2]
    N = KN // K
    rest = tuple(x.shape[2:])
    return x.reshape(T, K, N, *rest).swapaxes(0, 1).reshape(K, T * N, *rest)


def collect_seed_rollouts(envs, models: list[ActorCritic], actor: tuple, critic: tuple, log_std: torch.Tensor | None,
                          buf: Rollout, obs: np.ndarray, generators: list[torch.Generator],
                          tracker: EpisodeStats, runs: list, steps: np.ndarray, active: np.ndarray,
                          low=None, high=None) -> None:
    """:func:`collect_rollout` for K seeds at once: fill ``buf`` (``T x K*N``) with ``T`` steps of each active seed.

    ``envs`` is a :class:`~bellmanrl.deep.seed_envs.SeedEnvs` (seed ``k``'s own vector env of ``N``
    environments, all stepped in one call), ``obs[k]`` (``[K, N, obs_dim]``,
    float32, updated in place) its current observations, ``generators[k]`` its action sampler,
    ``tracker`` the running returns of all ``K*N`` environments (seed ``k``'s in ``kN ...``);
    seed ``k``'s envs fill columns ``kN .. kN+N-1`` of ``buf``. The K policies act in one
    stacked forward pass (``actor`` from :func:`~bellmanrl.deep.stacked.stacked_mlp`,
    ``log_std`` its ``[K, act_dim]`` Gaussian log-sigmas); each seed then draws its own noise
    from its own generator in the shapes a single-seed rollout draws, steps its own envs and
    logs its own episodes to ``runs[k]``. ``steps[k]`` grows by ``N`` a vector step. Seeds not
    ``active`` (stopped or done) are neither stepped nor drawn for; their columns keep stale
    values. The critic values are computed afterwards, as in :func:`collect_rollout`, in one
    stacked pass of the K critics (``critic``).
    """
    from bellmanrl.deep.stacked import stacked_acting_forward, stacked_forward

    T, KN = buf.rewards.shape
    K = envs.K
    N = KN // K
    discrete = models[0].discrete
    live = [int(k) for k in np.flatnonzero(active)]
    live_cols = np.repeat(np.asarray(active, dtype=bool), N)  # the columns of the seeds stepped
    finals: list[list[tuple[int, np.ndarray, np.ndarray]]] = [[] for _ in range(K)]
    b_obs = buf.obs.numpy().reshape(T, K, N, -1)
    b_act = buf.actions.numpy().reshape((T, K, N) + (() if discrete else (-1,)))
    b_logp = buf.log_probs.numpy().reshape(T, K, N)
    rew, term_b, trunc_b = (a.reshape(T, K, N) for a in (buf.rewards, buf.terminated, buf.truncated))
    if not discrete:
        ls = log_std.detach().numpy()
        std, logp_const = np.exp(ls)[:, None, :], -(ls + LOG_SQRT_2PI).sum(-1)[:, None]
    policy = stacked_acting_forward(actor)  # the K policies of this rollout, compiled
    if discrete:  # a whole rollout's uniforms per seed in one draw: the same numbers as T draws of (N, A)
        A = int(models[0].act_dim)
        uniforms = np.full((T, K, N, A), 0.5, dtype=np.float32)
        for k in live:
            uniforms[:, k] = torch.rand((T, N, A), generator=generators[k]).numpy()
    with torch.no_grad():
        for t in range(T):
            out = policy(obs)
            if discrete:
                noise = uniforms[t]
            else:  # normals are drawn step by step: torch's batched normal sampler orders its draws differently
                noise = np.zeros(out.shape, dtype=np.float32)
                for k in live:
                    noise[k] = torch.randn(out.shape[1:], generator=generators[k]).numpy()
            a_np, logp_np = _draw(out, noise, discrete, None if discrete else std, None if discrete else logp_const)
            b_obs[t] = obs
            b_act[t] = a_np
            b_logp[t] = logp_np
            env_a = a_np if discrete else np.clip(a_np, low, high)
            for k, idx, fo in envs.step(env_a, live, obs, rew[t], term_b[t], trunc_b[t]):
                finals[k].append((t, idx, fo))
            steps[live] += N
            ended = ((term_b[t] + trunc_b[t]).reshape(KN) > 0) & live_cols
            for i, ret, length in tracker.update_indexed(np.where(live_cols, rew[t].reshape(KN), 0.0), ended):
                runs[i // N].log_episode(steps[i // N], ret, length)
        # V(s_t) and V(s_T) of every seed in one stacked pass; V of truncated episodes' last
        # observations (rare) per seed
        v = stacked_forward(critic, torch.cat([seed_major(buf.obs, K), torch.from_numpy(obs)], 1))[0].squeeze(-1)
        buf.values.copy_(v[:, :T * N].reshape(K, T, N).transpose(0, 1).reshape(T, KN))
        buf.last_values = v[:, T * N:].reshape(KN).numpy().astype(np.float64)
        buf.final_values[:] = 0.0
        for k in live:
            if finals[k]:
                fv = models[k].value(torch.cat([torch.from_numpy(f[2]) for f in finals[k]])).numpy()
                j = 0
                for t, idx, fo in finals[k]:
                    buf.final_values[t, k * N + idx] = fv[j:j + len(idx)]
                    j += len(idx)
