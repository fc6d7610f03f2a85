"""Experience replay: a uniform ring buffer, proportional prioritized replay, n-step windows.

Transitions are stored as ``(obs, action, reward, discount, next_obs)`` where ``discount`` is
already ``gamma^k * (1 - terminated)`` and ``reward`` the k-step discounted sum, so one-step
and n-step transitions, terminations and truncations all use the same target
``reward + discount * v(next_obs)`` (see :mod:`bellmanrl.deep.value_targets`). ``next_obs``
is the *real* last observation (``final_obs`` for a finished episode), never the reset one.

Storage is preallocated NumPy (the large arrays in anonymous mappings, :func:`anonymous_zeros`,
so that first writes do not pay for huge-page attempts); sampling draws indices from an explicit
``np.random.Generator`` and hands NumPy views that ``torch.from_numpy`` wraps without copying.

Stacked frames (Atari's ``(4, 84, 84)`` uint8 observations) are stored once each in a
:class:`FrameStore`: consecutive observations share three of their four frames, so storing
``obs`` and ``next_obs`` whole keeps every frame eight times (53 GiB for a million transitions);
the store keeps each frame once (7.5 GiB for a million, with its slack) and a transition
keeps the frames' positions, from which :meth:`ReplayBuffer.take` rebuilds both stacks.
"""

from __future__ import annotations

import mmap
import sys
from collections import deque

import numpy as np
from numba import njit

from bellmanrl.deep.envs import real_next_obs
from bellmanrl.deep.value_targets import n_step_return
from bellmanrl.envs.atari import learning_signal
from bellmanrl.errors import CheckpointError, ConfigError


#: ``madvise``'s MADV_POPULATE_WRITE (Linux only: its value 23 where Python does not name it),
#: and how much of a frame store it asks for at once.
_MADV_POPULATE_WRITE = getattr(mmap, "MADV_POPULATE_WRITE", 23) if sys.platform.startswith("linux") else None
_POPULATE_CHUNK = 1 << 20


class ReplayBuffer:
    """Uniform replay over the last ``capacity`` transitions (Lin 1992; Mnih et al. 2015).

    With ``frame_envs`` (the number of environments feeding it) observations are stacks of
    frames, ``obs_shape = (stack, *frame_shape)``, kept in a :class:`FrameStore`: ``obs`` and
    ``next_obs`` then hold pointers, :func:`step_into_replay` feeds the store and :meth:`take`
    rebuilds the stacks. A transition whose frames the ring has overwritten (rare: see
    :func:`frame_store_size`) is never sampled.
    """

    def __init__(self, capacity: int, obs_shape: tuple[int, ...], rng: np.random.Generator,
                 obs_dtype=np.float32, action_shape: tuple[int, ...] = (), action_dtype=np.int64,
                 frame_envs: int | None = None):
        if capacity < 1:
            raise ConfigError(f"buffer_size must be >= 1, got {capacity}")
        from bellmanrl.resources import check_memory

        what = f"a replay buffer of buffer_size={capacity}"
        if frame_envs is not None:
            what += " (each frame stored once; lower buffer_size)"
        check_memory(replay_bytes(capacity, obs_shape, obs_dtype, action_shape, action_dtype, frame_envs), what)
        self.capacity = int(capacity)
        self.rng = rng
        self.frames = None
        stored_shape, stored_dtype = obs_shape, obs_dtype
        if frame_envs is not None:
            stack = int(obs_shape[0])
            self.frames = FrameStore(frame_store_size(capacity, frame_envs, stack), tuple(obs_shape[1:]), frame_envs,
                                     stack, obs_dtype)
            stored_shape, stored_dtype = (stack,), np.int64
        self.obs = anonymous_zeros((capacity, *stored_shape), stored_dtype)[0]
        self.next_obs = anonymous_zeros((capacity, *stored_shape), stored_dtype)[0]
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

    def add_frame_step(self, next_stack: np.ndarray, action, reward: float, clip: bool, terminal: bool,
                       gamma: float) -> int:
        """One environment's transition into a frame store: :meth:`FrameStore.advance` on
        ``next_stack`` and :meth:`add` of ``(current pointers, action, sign(reward) if clip else
        reward, 0 if terminal else gamma, next pointers)`` in one compiled call; returns its slot.

        The same stores as those calls (``tests/test_replay_fast_path.py``), without their dozen
        NumPy calls on arrays of one row: for the loop of one Atari game (:func:`step_one_into_replay`).
        """
        store, pos = self.frames, self.pos
        store.reserve(store.stack)  # the most a step pushes: a stack that is not a shift
        store.pushed = _frame_transition(store.frames, store.pushed, store.cur, next_stack, self.obs, self.next_obs,
                                         self.actions, self.rewards, self.discounts, pos, action, reward, clip,
                                         terminal, gamma)
        self.pos = pos + 1 if pos + 1 < self.capacity else 0
        if self.size < self.capacity:
            self.size += 1
        return pos

    def sample_indices(self, batch_size: int, n_batches: int | None = None) -> np.ndarray:
        """Uniform indices, shape ``(batch_size,)`` or ``(n_batches, batch_size)``."""
        shape = batch_size if n_batches is None else (n_batches, batch_size)
        idx = self.rng.integers(0, self.size, size=shape)
        if self.frames is not None:  # redraw the (rare) transitions whose frames were overwritten
            for _ in range(1000):
                dead = self.dead(idx)
                if not dead.any():
                    return idx
                idx[dead] = self.rng.integers(0, self.size, size=int(dead.sum()))
            raise ConfigError("the replay buffer's frame store holds too few live transitions: "
                              "its observations are not stacks of consecutive frames")
        return idx

    def dead(self, idx: np.ndarray) -> np.ndarray:
        """Whether each transition at ``idx`` lost a frame to the store's ring (always False without one)."""
        if self.frames is None:
            return np.zeros(np.shape(idx), dtype=bool)
        return self.obs[idx].min(axis=-1) < self.frames.floor

    def take(self, idx: np.ndarray) -> tuple[np.ndarray, ...]:
        """``(obs, actions, rewards, discounts, next_obs)`` at ``idx`` (any index shape)."""
        if self.frames is not None:
            gather = self.frames.gather
            return (gather(self.obs[idx]), self.actions[idx], self.rewards[idx], self.discounts[idx],
                    gather(self.next_obs[idx]))
        return self.obs[idx], self.actions[idx], self.rewards[idx], self.discounts[idx], self.next_obs[idx]

    # ------------------------------------------------------------------ checkpoints

    def state_dict(self) -> dict:
        """Contents as tensors (only the filled part), for a weights-only checkpoint."""
        import torch

        n = self.size
        state = {
            "obs": torch.from_numpy(self.obs[:n].copy()), "next_obs": torch.from_numpy(self.next_obs[:n].copy()),
            "actions": torch.from_numpy(self.actions[:n].copy()), "rewards": torch.from_numpy(self.rewards[:n].copy()),
            "discounts": torch.from_numpy(self.discounts[:n].copy()), "pos": int(self.pos), "size": int(n),
        }
        if self.frames is not None:
            state["frames"] = self.frames.state_dict()
        return state

    def load_state_dict(self, state: dict) -> None:
        """Restore contents saved by :meth:`state_dict`."""
        n = int(state["size"])
        if n > self.capacity or tuple(state["obs"].shape[1:]) != self.obs.shape[1:]:
            raise CheckpointError("replay buffer in the checkpoint does not fit this config")
        if (self.frames is None) != ("frames" not in state):
            raise CheckpointError("replay buffer in the checkpoint does not fit this config (frames stored once or not)")
        for name in ("obs", "next_obs", "actions", "rewards", "discounts"):
            getattr(self, name)[:n] = state[name].numpy()
        self.pos, self.size = int(state["pos"]), n
        if self.frames is not None:
            self.frames.load_state_dict(state["frames"])


class FrameStore:
    """Frames of stacked observations, each kept once in a ring; a stack is a row of pointers.

    Each environment's current observation is a row of ``stack`` pointers (:attr:`cur`);
    pointers count frames ever pushed, and frame ``p`` lives at ``p % n_frames`` until it is
    overwritten, ``n_frames`` pushes later. A step's next observation is the current one
    shifted by one frame (``FrameStackObservation``), so :meth:`advance` pushes only its newest
    frame -- after checking that the other frames are the ones the shifted pointers hold, so a
    stack that is not a shift (any other environment) is pushed whole and stays exact. A new
    episode's first observation is pushed by :meth:`start`: one frame when the stack repeats
    the reset frame (Gymnasium's padding), else every frame. Episode boundaries are therefore
    right by construction: a stack is rebuilt from the pointers it was stored with, never by
    looking back along the ring.
    """

    def __init__(self, n_frames: int, frame_shape: tuple[int, ...], n_envs: int, stack: int, dtype=np.uint8):
        self.n_frames = int(n_frames)
        self.stack = int(stack)
        self.frames, self._map = anonymous_zeros((self.n_frames, *frame_shape), dtype)
        self._frame_bytes = self.frames[0].nbytes if self.n_frames else 0
        # Bytes of the ring whose pages were asked for (:meth:`_populate_to`); all of them where
        # that cannot be done, the first touches then fault the pages in one at a time.
        self._ready = 0 if self._map is not None and _MADV_POPULATE_WRITE is not None else self.frames.nbytes
        self.pushed = 0
        self.cur = np.zeros((n_envs, self.stack), dtype=np.int64)
        self.synced = False  # False until :meth:`start` has seen the environments' observations

    @property
    def floor(self) -> int:
        """The oldest pointer whose frame is still stored."""
        return self.pushed - self.n_frames

    def _push(self, frames: np.ndarray) -> np.ndarray:
        n = len(frames)
        self.reserve(n)
        ptrs = self.pushed + np.arange(n, dtype=np.int64)
        self.frames[ptrs % self.n_frames] = frames
        self.pushed += n
        return ptrs

    def start(self, rows: np.ndarray, obs: np.ndarray) -> None:
        """Make ``obs`` (stacks, one per row in ``rows``) the current observations of those envs."""
        for i, o in zip(np.flatnonzero(rows) if rows.dtype == bool else rows, obs):
            if (o == o[-1]).all():  # padded with the reset frame: one frame is enough
                self.cur[i] = self._push(o[-1:])[0]
            else:
                self.cur[i] = self._push(o)
        self.synced = True

    def advance(self, next_obs: np.ndarray) -> np.ndarray:
        """Pointers of every env's next observation (which becomes current); returns a copy."""
        k = self.stack
        if len(next_obs) == 1:  # one environment, the usual Atari DQN: no gathers, one frame pushed
            row = self.cur[0]
            if k == 1 or self._holds(row[1:], next_obs[0, :-1]):
                row[:-1] = row[1:]
                row[-1] = self._push_one(next_obs[0, -1])
            else:
                row[:] = self._push(next_obs[0])
            return self.cur.copy()
        if k > 1:
            shifted = self.frames[self.cur[:, 1:] % self.n_frames]
            same = (shifted == next_obs[:, :-1]).reshape(len(next_obs), -1).all(axis=1)
        else:
            same = np.ones(len(next_obs), dtype=bool)
        if same.all():
            new = self._push(next_obs[:, -1])
            self.cur[:, :-1] = self.cur[:, 1:]
            self.cur[:, -1] = new
        else:
            for i in range(len(next_obs)):
                if same[i]:
                    self.cur[i, :-1] = self.cur[i, 1:].copy()
                    self.cur[i, -1] = self._push(next_obs[i, -1:])[0]
                else:
                    self.cur[i] = self._push(next_obs[i])
        return self.cur.copy()

    def _push_one(self, frame: np.ndarray) -> int:
        p = self.pushed
        if (p + 1) * self._frame_bytes > self._ready and p < self.n_frames:
            self._populate_to((p + 1) * self._frame_bytes)
        self.frames[p % self.n_frames] = frame
        self.pushed = p + 1
        return p

    def reserve(self, n: int) -> None:
        """Have the pages of the next ``n`` pushes asked for (:meth:`_populate_to`), on the first pass."""
        end = min(self.pushed + n, self.n_frames) * self._frame_bytes  # the first pass's end
        if end > self._ready:
            self._populate_to(end)

    def _populate_to(self, end: int) -> None:
        """Ask the kernel for the ring's pages up to byte ``end``, a MiB at a time, before the first
        pass of pushes writes them (``MADV_POPULATE_WRITE``, Linux 5.14): one call a MiB instead of a
        page fault every 4 KiB, 2.5 us a first frame write against 4.4-7.2 here (16 Dec 2026). The
        pages are the ones the writes would fault in, at most a MiB ahead of them."""
        total = self.frames.nbytes
        while self._ready < end:
            length = min(_POPULATE_CHUNK, total - self._ready)
            try:
                self._map.madvise(_MADV_POPULATE_WRITE, self._ready, length)
            except (OSError, ValueError):  # an older kernel: the writes fault the pages in
                self._ready = total
                return
            self._ready += length

    def _holds(self, ptrs: np.ndarray, frames: np.ndarray) -> bool:
        """Whether the frames at pointers ``ptrs`` hold ``frames``'s bytes; a slice, not a gather,
        when they are consecutive in the ring (as the frames of one environment's stack are)."""
        first, last = int(ptrs[0]), int(ptrs[-1])
        start = first % self.n_frames
        if last - first == len(ptrs) - 1 and start + len(ptrs) <= self.n_frames:
            held = self.frames[start:start + len(ptrs)]
        else:
            held = self.frames[ptrs % self.n_frames]
        return held.tobytes() == frames.tobytes()  # 1.3 us against (held == frames).all()'s 3.2 for three frames

    def gather(self, ptrs: np.ndarray) -> np.ndarray:
        """The stacks of pointer rows ``ptrs`` (any leading shape): ``(..., stack, *frame_shape)``."""
        return self.frames[ptrs % self.n_frames]

    def state_dict(self) -> dict:
        import torch

        return {"frames": torch.from_numpy(self.frames.copy()), "pushed": int(self.pushed)}

    def load_state_dict(self, state: dict) -> None:
        if tuple(state["frames"].shape) != self.frames.shape:
            raise CheckpointError("the frame store in the checkpoint does not fit this config")
        self.frames[:] = state["frames"].numpy()
        self._ready = self.frames.nbytes  # every page written
        self.pushed = int(state["pushed"])
        self.synced = False  # the environments restart: their first observations are pushed again


def anonymous_zeros(shape: tuple[int, ...], dtype) -> tuple[np.ndarray, "mmap.mmap | None"]:
    """``np.zeros(shape, dtype)`` in an anonymous private mapping with no huge-page advice, and the mapping.

    NumPy advises huge pages (``madvise(MADV_HUGEPAGE)``) on every array of 4 MiB or more; where
    the kernel's ``transparent_hugepage/defrag`` is ``madvise`` (the kernel's default) each
    first write to such memory then tries to compact a huge page first, and on this machine (a
    Firecracker VM, none granted) writing 84x84 frames into a fresh ``np.zeros`` store took
    22.6 us a frame against 4.4 in a plain mapping (1.0 once touched; 16 Dec 2026), a replay
    being filled for its first ``buffer_size`` steps. The pages are the kernel's default kind
    (huge where its policy is ``always``), given on first touch as with ``np.zeros``; the
    mapping (None for an empty array) lets :class:`FrameStore` ask for them ahead.
    """
    dtype = np.dtype(dtype)
    nbytes = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
    if nbytes == 0:
        return np.zeros(shape, dtype=dtype), None
    if hasattr(mmap, "MAP_PRIVATE"):  # POSIX: private, so a forked worker does not share it
        buf = mmap.mmap(-1, nbytes, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS)
    else:
        buf = mmap.mmap(-1, nbytes)
    return np.frombuffer(buf, dtype=dtype).reshape(shape), buf


def replay_bytes(capacity: int, obs_shape, obs_dtype=np.float32, action_shape=(), action_dtype=np.int64,
                 frame_envs: int | None = None) -> float:
    """Bytes a :class:`ReplayBuffer` of ``capacity`` transitions takes (what :func:`check_memory` is asked for).

    Observations stored whole take ``2 * capacity`` of them (``obs`` and ``next_obs``); frames
    stored once take :func:`frame_store_size` frames plus two rows of ``stack`` pointers a
    transition: for a million Atari transitions 7.5 GiB instead of 53 GiB.
    """
    obs_bytes = np.dtype(obs_dtype).itemsize * int(np.prod(obs_shape))
    per = np.dtype(action_dtype).itemsize * int(np.prod(action_shape)) + 8  # action, reward, discount
    if frame_envs is None:
        return float(capacity) * (2 * obs_bytes + per)
    stack = int(obs_shape[0])
    return (float(frame_store_size(capacity, frame_envs, stack)) * obs_bytes / stack
            + float(capacity) * (2 * 8 * stack + per))


def frame_store_size(capacity: int, n_envs: int, stack: int) -> int:
    """Frames a store for ``capacity`` transitions holds: one a transition, plus 1/8 slack for
    the extra frames of episode starts (a lost life is no episode start; a game of Pong or
    Breakout lasts hundreds of steps), plus a few stacks per environment."""
    return int(capacity) + int(capacity) // 8 + 4 * stack * int(n_envs) + 64


@njit(cache=True)
def _frame_transition(frames, pushed, cur, next_stack, obs, next_obs, actions, rewards, discounts, pos, action,
                      reward, clip, terminal, gamma):
    """:meth:`ReplayBuffer.add_frame_step`'s work; returns the store's new count of pushed frames.

    ``cur[0]`` is the environment's row of pointers (advanced in place by :func:`_advance_row`),
    ``next_stack`` its next observation. The reward is clipped as ``np.sign`` does (0 stays 0,
    also -0.0; NaN stays NaN), the discount is ``gamma`` or 0 at a terminal step.
    """
    cur = cur[0]
    k = cur.shape[0]
    for j in range(k):
        obs[pos, j] = cur[j]
    ring = frames.reshape((frames.shape[0], -1))
    new = next_stack.reshape((k, -1))
    if ring.shape[1] * frames.itemsize % 8 == 0:  # as 64-bit words: three frames compared in 0.7 us, 4.8 as bytes
        pushed = _advance_row(ring.view(np.uint64), new.view(np.uint64), cur, pushed)
    else:
        pushed = _advance_row(ring, new, cur, pushed)
    for j in range(k):
        next_obs[pos, j] = cur[j]
    actions[pos] = action
    if clip:
        if reward > 0.0:
            reward = 1.0
        elif reward < 0.0:
            reward = -1.0
        elif reward == 0.0:
            reward = 0.0
    rewards[pos] = reward
    discounts[pos] = 0.0 if terminal else gamma
    return pushed


@njit(cache=True)
def _advance_row(ring, new, cur, pushed):
    """:meth:`FrameStore.advance` of one row of pointers ``cur`` to the stack ``new`` (frames as rows
    of ``ring``'s words); returns the new count of pushed frames.

    The frames ``cur[1:]`` point to are compared with ``new[:-1]`` as :meth:`FrameStore._holds`
    does: a shift pushes the newest frame only, anything else the whole stack. Element loops
    without an early exit, which LLVM vectorizes: numba's row assignment took 2.2 us a frame.
    """
    n_frames, k, m = ring.shape[0], cur.shape[0], ring.shape[1]
    shift = True
    for j in range(1, k if m else 1):  # (frames of no bytes are all equal)
        held, want = ring[cur[j] % n_frames], new[j - 1]
        diff = held[0] ^ want[0]
        for b in range(1, m):
            diff |= held[b] ^ want[b]
        if diff:
            shift = False
            break
    first = k - 1 if shift else 0  # the frames pushed: the newest, or all
    for j in range(first):
        cur[j] = cur[j + 1]
    for j in range(first, k):
        dest, src = ring[pushed % n_frames], new[j]
        for b in range(m):
            dest[b] = src[b]
        cur[j] = pushed
        pushed += 1
    return pushed


@njit(cache=True)
def _sum_tree_set(tree: np.ndarray, leaf0: int, slots: np.ndarray, priorities: np.ndarray) -> None:
    """Set leaves ``leaf0 + slots`` to ``priorities`` and recompute their ancestors' sums.

    Slot by slot, each walk up to the root: a parent shared by several slots is summed again
    after each of its children has its final value, so every node ends as the sum of its two
    children (the same additions as a level-by-level pass; a repeated slot keeps its last
    priority). Compiled because a gradient step updates a batch of priorities, about 17 levels
    each at 100k transitions: as NumPy calls (one ``np.unique`` a level) that cost ~0.4 ms a
    step, a tenth of a small network's whole update.
    """
    for i in range(slots.shape[0]):
        node = leaf0 + slots[i]
        tree[node] = priorities[i]
        node //= 2
        while node >= 1:
            tree[node] = tree[2 * node] + tree[2 * node + 1]
            node //= 2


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
        _sum_tree_set(self.tree, self.leaf0, np.asarray(slots, dtype=np.int64),
                      np.asarray(priorities, dtype=np.float64))

    def add(self, obs, actions, rewards, discounts, next_obs) -> np.ndarray:
        slots = super().add(obs, actions, rewards, discounts, next_obs)
        if len(slots):
            self._set(slots, np.full(len(slots), self.max_priority ** self.alpha))
        return slots

    def add_frame_step(self, next_stack, action, reward, clip, terminal, gamma) -> int:
        """:meth:`ReplayBuffer.add_frame_step`, the new transition given the largest priority (as :meth:`add`)."""
        slot = super().add_frame_step(next_stack, action, reward, clip, terminal, gamma)
        self._set(np.array([slot]), np.array([self.max_priority ** self.alpha]))
        return slot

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
        dead = self.dead(idx)
        if dead.any():  # frames overwritten: never replay them again, draw the batch anew
            self._set(np.unique(idx[dead]), np.zeros(len(np.unique(idx[dead]))))
            if self.tree[1] <= 0:
                raise ConfigError("the replay buffer's frame store holds no live transitions")
            return self.sample(batch_size, beta)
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
    ``per_alpha`` and ``per_eps`` fields): uniform or proportional prioritized. An Atari game
    (an ``ALE/`` id: stacked uint8 frames) stores each frame once (:class:`FrameStore`)."""
    from bellmanrl.envs.atari import is_atari_id

    frames = is_atari_id(config.env_id) and len(obs_shape) == 3 and np.dtype(obs_dtype) == np.uint8
    kwargs = {"obs_dtype": obs_dtype, "frame_envs": config.n_envs if frames else None}
    if config.prioritized:
        return PrioritizedReplayBuffer(config.buffer_size, obs_shape, rng, alpha=config.per_alpha,
                                       eps=config.per_eps, **kwargs)
    return ReplayBuffer(config.buffer_size, obs_shape, rng, **kwargs)


def step_into_replay(envs, obs: np.ndarray, actions: np.ndarray, buffer: ReplayBuffer, windows: "NStepWindows | None",
                     gamma: float, obs_dtype=np.float32) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One vector step of ``envs`` stored as transitions; returns ``(next_obs, rewards, done)``.

    The stored next observation is the real last one of a finished episode
    (:func:`bellmanrl.deep.envs.real_next_obs`), the discount ``gamma (1 - terminated)`` (a
    truncation bootstraps), or the closed n-step windows when ``windows`` is given.
    """
    next_obs, rewards, terminated, truncated, info = envs.step(actions)
    next_obs = next_obs.astype(obs_dtype, copy=False)
    real_next = real_next_obs(next_obs, terminated, truncated, info)
    done = terminated | truncated
    # What is learned from: an Atari game's rewards clipped and its lost lives terminal; the
    # caller gets the true rewards and episode ends (for the log).
    r_learn, term_learn = learning_signal(rewards, terminated, getattr(envs, "life_lost", None))
    store = buffer.frames
    if store is not None:  # frames stored once: the transitions hold pointers
        if not store.synced:
            store.start(np.arange(len(obs)), obs)
        obs, real_next = store.cur.copy(), store.advance(real_next)
        if np.count_nonzero(done):  # a third of ndarray.any's cost on a few flags, once a step
            store.start(done, next_obs[done])
    if windows is None:
        buffer.add(obs, actions, r_learn, np.float32(gamma) * np.logical_not(term_learn), real_next)
    else:
        ready = windows.push(obs, actions, r_learn, term_learn, truncated, real_next)
        if ready is not None:
            buffer.add(*ready)
    return next_obs, rewards, done


def step_one_into_replay(envs, obs: np.ndarray, action, buffer: ReplayBuffer, gamma: float,
                         obs_dtype=np.uint8) -> tuple[np.ndarray, float, bool]:
    """:func:`step_into_replay` for one environment whose frames ``buffer`` stores once, without
    n-step windows (the value-based learners on one Atari game): returns ``(next_obs, reward,
    done)``, the true reward and end as Python scalars. ``obs`` is read before the step only, so
    ``envs.copy`` may be False.

    The same transitions as :func:`step_into_replay` (``tests/test_replay_fast_path.py``), stored
    by one compiled call (:meth:`ReplayBuffer.add_frame_step`) after a step of
    :meth:`SameStepVectorEnv.step_one`. In the zoo's Breakout case before learning starts this
    replay work took 12-14 us a step against 22-26 for :func:`step_into_replay`, of which 2.5 us
    are the first writes into the frame store's fresh pages (timers around the calls, three 30k-step
    runs of each in turn, 17 Dec 2026, load average 1.3-1.6).
    """
    store = buffer.frames
    if not store.synced:  # before the step: ``obs`` may be the environment's array, which it overwrites
        store.start(np.arange(1), obs)
    next_obs, reward, terminated, truncated, info = envs.step_one(action)
    next_obs, reward = next_obs.astype(obs_dtype, copy=False), float(reward)
    done = bool(terminated or truncated)
    real_next = next_obs
    if done:
        real_next = real_next_obs(next_obs, np.array([terminated]), np.array([truncated]), info)
    lost = getattr(envs, "life_lost", None)  # as learning_signal: rewards clipped, a lost life terminal
    terminal = bool(terminated) or (lost is not None and bool(lost[0]))
    buffer.add_frame_step(real_next[0], action, reward, lost is not None, terminal, gamma)
    if done:
        store.start(np.arange(1), next_obs)
    return next_obs, reward, done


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
                    G, disc = n_step_return([r for (_, _, r) in q], g, bool(terminated[i]))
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
