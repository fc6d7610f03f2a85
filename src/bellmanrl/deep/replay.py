"""Experience replay: a uniform ring buffer, proportional prioritized replay, n-step windows.

Transitions are stored as ``(obs, action, reward, discount, next_obs)`` where ``discount`` is
already ``gamma^k * (1 - terminated)`` and ``reward`` the k-step discounted sum, so one-step
and n-step transitions, terminations and truncations all use the same target
``reward + discount * v(next_obs)`` (see :mod:`bellmanrl.deep.value_targets`). ``next_obs``
is the *real* last observation (``final_obs`` for a finished episode), never the reset one.

Storage is preallocated NumPy; sampling draws indices from an explicit
``np.random.Generator`` and hands NumPy views that ``torch.from_numpy`` wraps without copying.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from bellmanrl.errors import CheckpointError, ConfigError


class ReplayBuffer:
    """Uniform replay over the last ``capacity`` transitions (Lin 1992; Mnih et al. 2015)."""

    def __init__(self, capacity: int, obs_shape: tuple[int, ...], rng: np.random.Generator,
                 obs_dtype=np.float32, action_shape: tuple[int, ...] = (), action_dtype=np.int64):
        if capacity < 1:
            raise ConfigError(f"buffer_size must be >= 1, got {capacity}")
        from bellmanrl.resources import check_memory

        per = 2 * np.dtype(obs_dtype).itemsize * int(np.prod(obs_shape)) + np.dtype(action_dtype).itemsize * int(np.prod(action_shape)) + 8
        check_memory(float(capacity) * per, f"a replay buffer of buffer_size={capacity}")
        self.capacity = int(capacity)
        self.rng = rng
        self.obs = np.zeros((capacity, *obs_shape), dtype=obs_dtype)
        self.next_obs = np.zeros((capacity, *obs_shape), dtype=obs_dtype)
        self.actions = np.zeros((capacity, *action_shape), dtype=action_dtype)
        self.rewards = np.zeros(capacity, dtype=np.float32)
        self.discounts = np.zeros(capacity, dtype=np.float32)
        self.pos = 0
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def add(self, obs, actions, rewards, discounts, next_obs) -> np.ndarray:
        """Append a batch of transitions (leading axis = transitions); return their slots."""
        n = len(rewards)
        if n == 0:
            return np.zeros(0, dtype=np.int64)
        if self.pos + n <= self.capacity:
            idx = slice(self.pos, self.pos + n)
            slots = np.arange(self.pos, self.pos + n)
        else:
            slots = (self.pos + np.arange(n)) % self.capacity
            idx = slots
        self.obs[idx] = obs
        self.next_obs[idx] = next_obs
        self.actions[idx] = actions
        self.rewards[idx] = rewards
        self.discounts[idx] = discounts
        self.pos = (self.pos + n) % self.capacity
        self.size = min(self.size + n, self.capacity)
        return slots

    def sample_indices(self, batch_size: int, n_batches: int | None = None) -> np.ndarray:
        """Uniform indices, shape ``(batch_size,)`` or ``(n_batches, batch_size)``."""
        shape = batch_size if n_batches is None else (n_batches, batch_size)
        return self.rng.integers(0, self.size, size=shape)

    def take(self, idx: np.ndarray) -> tuple[np.ndarray, ...]:
        """``(obs, actions, rewards, discounts, next_obs)`` at ``idx`` (any index shape)."""
        return self.obs[idx], self.actions[idx], self.rewards[idx], self.discounts[idx], self.next_obs[idx]

    # ------------------------------------------------------------------ checkpoints

    def state_dict(self) -> dict:
        """Contents as tensors (only the filled part), for a weights-only checkpoint."""
        import torch

        n = self.size
        return {
            "obs": torch.from_numpy(self.obs[:n].copy()), "next_obs": torch.from_numpy(self.next_obs[:n].copy()),
            "actions": torch.from_numpy(self.actions[:n].copy()), "rewards": torch.from_numpy(self.rewards[:n].copy()),
            "discounts": torch.from_numpy(self.discounts[:n].copy()), "pos": int(self.pos), "size": int(n),
        }

    def load_state_dict(self, state: dict) -> None:
        """Restore contents saved by :meth:`state_dict`."""
        n = int(state["size"])
        if n > self.capacity or tuple(state["obs"].shape[1:]) != self.obs.shape[1:]:
            raise CheckpointError("replay buffer in the checkpoint does not fit this config")
        for name in ("obs", "next_obs", "actions", "rewards", "discounts"):
            getattr(self, name)[:n] = state[name].numpy()
        self.pos, self.size = int(state["pos"]), n


class PrioritizedReplayBuffer(ReplayBuffer):
    """Proportional prioritized replay (Schaul et al. 2016): P(i) = p_i^alpha / sum_k p_k^alpha.

    Priorities live in an array-backed sum tree; sampling is stratified (one draw per equal
    slice of the total mass) and walks the tree for the whole batch at once. Importance weights
    ``(N P(i))^-beta`` are normalised by their batch maximum; ``beta`` is annealed by the caller.
    New transitions get the largest priority seen so far, so each is replayed at least once soon.
    """

    def __init__(self, capacity: int, obs_shape, rng, alpha: float = 0.6, eps: float = 1e-6, **kwargs):
        super().__init__(capacity, obs_shape, rng, **kwargs)
        if not 0.0 <= alpha <= 1.0:
            raise ConfigError(f"per_alpha must lie in [0, 1], got {alpha}")
        self.alpha = float(alpha)
        self.eps = float(eps)
        self.leaf0 = 1
        while self.leaf0 < capacity:
            self.leaf0 *= 2
        self.tree = np.zeros(2 * self.leaf0, dtype=np.float64)  # node i has children 2i, 2i+1; root 1
        self.max_priority = 1.0

    def _set(self, slots: np.ndarray, priorities: np.ndarray) -> None:
        nodes = np.asarray(slots, dtype=np.int64) + self.leaf0
        self.tree[nodes] = priorities
        nodes = np.unique(nodes // 2)
        while nodes[0] >= 1:
            self.tree[nodes] = self.tree[2 * nodes] + self.tree[2 * nodes + 1]
            if nodes[0] == 1:
                break
            nodes = np.unique(nodes // 2)

    def add(self, obs, actions, rewards, discounts, next_obs) -> np.ndarray:
        slots = super().add(obs, actions, rewards, discounts, next_obs)
        if len(slots):
            self._set(slots, np.full(len(slots), self.max_priority ** self.alpha))
        return slots

    def sample(self, batch_size: int, beta: float) -> tuple[np.ndarray, np.ndarray]:
        """Indices drawn in proportion to priority and their importance weights."""
        total = self.tree[1]
        bounds = (np.arange(batch_size) + self.rng.random(batch_size)) * (total / batch_size)
        nodes = np.ones(batch_size, dtype=np.int64)
        while nodes[0] < self.leaf0:
            left = 2 * nodes
            go_right = bounds > self.tree[left]
            bounds = np.where(go_right, bounds - self.tree[left], bounds)
            nodes = left + go_right
        idx = np.minimum(nodes - self.leaf0, self.size - 1)
        p = self.tree[idx + self.leaf0] / total
        w = (self.size * np.maximum(p, 1e-12)) ** (-beta)
        return idx, (w / w.max()).astype(np.float32)

    def update_priorities(self, idx: np.ndarray, td_errors: np.ndarray) -> None:
        """Set priorities to ``(|td error| + eps)^alpha``."""
        pr = np.abs(np.asarray(td_errors, dtype=np.float64)) + self.eps
        self.max_priority = max(self.max_priority, float(pr.max()))
        self._set(idx, pr ** self.alpha)

    def state_dict(self) -> dict:
        import torch

        out = super().state_dict()
        out["priorities"] = torch.from_numpy(self.tree[self.leaf0:self.leaf0 + self.size].copy())
        out["max_priority"] = float(self.max_priority)
        return out

    def load_state_dict(self, state: dict) -> None:
        super().load_state_dict(state)
        self.tree[:] = 0.0
        if self.size:
            self._set(np.arange(self.size), state["priorities"].numpy())
        self.max_priority = float(state["max_priority"])


def make_replay(config, obs_shape: tuple[int, ...], rng: np.random.Generator, obs_dtype=np.float32) -> ReplayBuffer:
    """The replay buffer a Q learner's ``config`` asks for (its ``buffer_size``, ``prioritized``,
    ``per_alpha`` and ``per_eps`` fields): uniform or proportional prioritized."""
    if config.prioritized:
        return PrioritizedReplayBuffer(config.buffer_size, obs_shape, rng, alpha=config.per_alpha,
                                       eps=config.per_eps, obs_dtype=obs_dtype)
    return ReplayBuffer(config.buffer_size, obs_shape, rng, obs_dtype=obs_dtype)


def step_into_replay(envs, obs: np.ndarray, actions: np.ndarray, buffer: ReplayBuffer, windows: "NStepWindows | None",
                     gamma: float, obs_dtype=np.float32) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One vector step of ``envs`` stored as transitions; returns ``(next_obs, rewards, done)``.

    The stored next observation is the real last one of a finished episode
    (:func:`bellmanrl.deep.envs.real_next_obs`), the discount ``gamma (1 - terminated)`` (a
    truncation bootstraps), or the closed n-step windows when ``windows`` is given.
    """
    from bellmanrl.deep.envs import real_next_obs

    next_obs, rewards, terminated, truncated, info = envs.step(actions)
    next_obs = next_obs.astype(obs_dtype, copy=False)
    real_next = real_next_obs(next_obs, terminated, truncated, info)
    if windows is None:
        buffer.add(obs, actions, rewards, np.float32(gamma) * (1.0 - terminated), real_next)
    else:
        ready = windows.push(obs, actions, rewards, terminated, truncated, real_next)
        if ready is not None:
            buffer.add(*ready)
    return next_obs, rewards, terminated | truncated


class NStepWindows:
    """Turn one-step transitions of ``n_envs`` environments into n-step ones (Sutton 1988).

    ``push`` takes one vector step and returns the transitions whose window closed: full
    windows of n steps, and on an episode end every pending window of that env, shortened,
    with discount 0 on termination and ``gamma^k`` on truncation (bootstrapping from the final
    observation).
    """

    def __init__(self, n_envs: int, n: int, gamma: float):
        if n < 1:
            raise ConfigError(f"n_step must be >= 1, got {n}")
        self.n, self.gamma = int(n), float(gamma)
        self.pending = [deque() for _ in range(n_envs)]

    def push(self, obs, actions, rewards, terminated, truncated, next_obs):
        """One vector step -> ``(obs, actions, G, discount, next_obs)`` arrays (maybe empty)."""
        out_o, out_a, out_g, out_d, out_n = [], [], [], [], []
        g = self.gamma
        for i, q in enumerate(self.pending):
            q.append((obs[i], actions[i], float(rewards[i])))
            done = bool(terminated[i]) or bool(truncated[i])
            if len(q) == self.n or done:
                while q:
                    G = 0.0
                    for (_, _, r) in reversed(q):
                        G = r + g * G
                    disc = 0.0 if terminated[i] else g ** len(q)
                    o0, a0, _ = q.popleft()
                    out_o.append(o0)
                    out_a.append(a0)
                    out_g.append(G)
                    out_d.append(disc)
                    out_n.append(next_obs[i])
                    if not done:
                        break
        if not out_o:
            return None
        return np.stack(out_o), np.stack(out_a), np.asarray(out_g), np.asarray(out_d), np.stack(out_n)

    def clear(self) -> None:
        for q in self.pending:
            q.clear()
