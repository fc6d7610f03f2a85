"""DQN for K seeds at once: K stacked Q networks, one batched gradient step for all of them.

The same algorithm as :func:`bellmanrl.deep.dqn.train`, written over a seed axis. Every seed
keeps what a single run keeps -- its network, target network and Adam moments (row ``k`` of
the stacked tensors of :mod:`bellmanrl.deep.stacked`), its replay buffer and its two NumPy
generators (exploration, replay sampling, derived from its seed exactly as a single run derives
them), its epsilon schedule (which counts its own episodes), its environments (reset with its
own seeds) and its own :class:`~bellmanrl.deep.run.Run` folder. Shared: only the arithmetic of
a training phase, where the forward and backward passes of all K networks are batched matrix
products (``baddbmm`` / ``bmm`` over the seed axis) and the clip plus Adam of all K rows is one
compiled call (each seed clipped by its own gradient norm).

Seeds run in lock step: they share ``n_envs``, ``train_freq`` and ``gradient_steps``, so every
seed trains, updates its target and checkpoints at the same environment step as its single run
would. A seed whose TD errors go non-finite stops alone: its ``run.check_finite`` ends its run
with its last good checkpoint, its environments stop, its optimizer row is frozen, and the
others go on.

Supported: what the single run's written-out gradient step supports (plain relu/tanh MLP Q
network on flat observations, Huber or squared loss, CPU), with or without Double DQN, n-step
returns, target network or none, linear or exponential exploration. Anything else (dueling
heads, CNNs, prioritized replay, ``hand_gradients = false``, CUDA) is trained by
:func:`bellmanrl.deep.dqn.train` seed after seed: :func:`supports` says which.

K = 1 runs the same algorithm as ``train`` on the same random streams; the episodes before
``learning_starts`` are identical, later ones differ only by float rounding (batched products
sum in another order), which a chaotic learner amplifies -- ``tests/test_deep_seeds.py``
checks identity before learning and equality in distribution after it.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import torch

from bellmanrl.deep import envs as envs_mod
from bellmanrl.deep import q_step
from bellmanrl.deep.mlp_backprop import compiled_mlp, plain_mlp
from bellmanrl.deep.q_config import epsilon
from bellmanrl.deep.q_loop import discrete_spaces
from bellmanrl.deep.q_step import td_loss
from bellmanrl.deep.replay import NStepWindows, make_replay, step_into_replay
from bellmanrl.deep.run import Run, TrainResult, capture_rng, restore_rng, set_torch_threads
from bellmanrl.deep.seeds import check_seed_configs
from bellmanrl.deep.stacked import StackedAdam, StackedParams, stacked_backward, stacked_forward, stacked_mlp
from bellmanrl.deep.value_targets import double_q_target, q_learning_target
from bellmanrl.errors import CheckpointError, ConfigError


def supports(config) -> str | None:
    """None when the batched path trains ``config``; else why not (then seeds run one after another)."""
    c = config
    if c.device != "cpu":
        return "the batched path runs on CPU only"
    if c.dueling:
        return "dueling heads are not batched"
    if c.prioritized:
        return "prioritized replay is not batched"
    if not c.hand_gradients or not q_step.has_written_out_gradient(c.loss):
        return "only the written-out Huber/squared TD gradient is batched"
    return None


class _Seed:
    """What one seed owns: its generators, environments, replay, counters and run."""

    def __init__(self, config, run: Run, env_fn, obs_dtype=np.float32):
        self.c, self.run = config, run
        streams = np.random.SeedSequence(config.seed).spawn(2)
        self.rng_explore = np.random.default_rng(streams[0])
        self.rng_replay = np.random.default_rng(streams[1])
        self.envs = envs_mod.make_vec_env(config.env_id, config.n_envs, env_kwargs=config.env_kwargs, env_fn=env_fn,
                                          gym_packages=config.gym_packages)
        self.obs_dtype = obs_dtype
        self.episodes = 0
        self.active = True
        self.result: TrainResult | None = None
        self.stats = envs_mod.EpisodeStats(config.n_envs)


def train_seeds(configs: list, runs: list[Run], *, resume_states: list[dict | None] | None = None,
                progress: bool = False, env_fn: Callable | None = None) -> list[TrainResult]:
    """Train DQN for every config of ``configs`` (one a seed) together; ``runs[i]`` logs seed i.

    ``resume_states[i]`` is seed i's checkpoint or None; resumed seeds must all be at one step.
    Configs the batched path does not support (:func:`supports`) are trained one after another
    by :func:`bellmanrl.deep.dqn.train`. Returns one :class:`TrainResult` per seed, in order.
    """
    from bellmanrl.deep import dqn

    resume_states = check_seed_configs(configs, runs, resume_states)
    steps = {int(s["step"]) if s is not None else 0 for s in resume_states}
    if supports(configs[0]) is not None or len(steps) > 1:
        return [dqn.train(c, r, resume_state=s, progress=progress, env_fn=env_fn)
                for c, r, s in zip(configs, runs, resume_states)]

    c = configs[0]
    set_torch_threads(c.torch_threads)
    group = seeds_per_group(c, env_fn, len(configs))
    if group < len(configs):  # K seeds' training state would not fit in cache: batch as many as fit
        out: list[TrainResult] = []
        for i in range(0, len(configs), group):
            sl = slice(i, i + group)
            if group == 1:
                out.append(dqn.train(configs[i], runs[i], resume_state=resume_states[i], progress=progress and i == 0,
                                     env_fn=env_fn))
            else:
                out.extend(_train_batched(configs[sl], runs[sl], resume_states[sl], progress and i == 0, env_fn))
        return out
    return _train_batched(configs, runs, resume_states, progress, env_fn)


def cache_bytes() -> int:
    """Bytes of one core's level-2 cache (Linux sysfs), or 1 MiB where it cannot be read."""
    try:
        with open("/sys/devices/system/cpu/cpu0/cache/index2/size", encoding="ascii") as fh:
            text = fh.read().strip().upper()
        scale = {"K": 1024, "M": 1024 ** 2}.get(text[-1:], 1)
        return int(text.rstrip("KM")) * scale
    except (OSError, ValueError):
        return 1024 ** 2


def seeds_per_group(config, env_fn, k: int) -> int:
    """How many seeds to batch together: as many as keep their training state in one core's L2 cache.

    Why: a seed's state -- parameters, gradients, two Adam moments and the target network, 20 bytes
    a parameter -- is read and written on every gradient step. One seed of the zoo's 256x256 Q
    network holds 1.35 MB, which stays in a 2 MB L2 cache through its own run; five seeds
    interleaved step by step (6.8 MB) are served from L3, and on this machine that made five
    batched seeds about 1.4x slower than five runs one after another, although the batched path
    makes a fifth of the calls. Small networks (64x64: 90 kB a seed) batch by the dozen.
    """
    probe = envs_mod.make_vec_env(config.env_id, 1, env_kwargs=config.env_kwargs, env_fn=env_fn,
                                  gym_packages=config.gym_packages)
    try:
        obs_shape, n_actions = discrete_spaces(probe)
    finally:
        probe.close()
    sizes = [int(np.prod(obs_shape)), *config.hidden, n_actions]
    n_params = sum(a * b + b for a, b in zip(sizes[:-1], sizes[1:]))
    return int(max(1, min(k, cache_bytes() // (20 * n_params))))


def _train_batched(configs, runs, resume_states, progress, env_fn) -> list[TrainResult]:
    """The batched loop: all of ``configs`` in lock step, one stacked gradient step for all."""
    from bellmanrl.deep import dqn

    c = configs[0]
    K = len(configs)
    for run, cfg in zip(runs, configs):
        if not run.algo:
            run.algo, run.config = dqn.NAME, cfg
    seeds = [_Seed(cfg, run, env_fn) for cfg, run in zip(configs, runs)]
    obs_shape, n_actions = discrete_spaces(seeds[0].envs)
    if len(obs_shape) != 1:
        for s in seeds:
            s.envs.close()
        return [dqn.train(cfg, r, resume_state=st, progress=progress, env_fn=env_fn)
                for cfg, r, st in zip(configs, runs, resume_states)]

    # each seed's network initialised from torch's RNG seeded by its seed, as a single run does;
    # the target network built next draws from it too (its weights are then the online ones)
    has_target = c.target_update_interval > 0
    qs, targets, torch_states = [], [], []
    for cfg in configs:
        torch.manual_seed(cfg.seed)
        qs.append(dqn.build_q(cfg, obs_shape, n_actions))
        targets.append(dqn.build_q(cfg, obs_shape, n_actions))
        targets[-1].load_state_dict(qs[-1].state_dict())
        torch_states.append(torch.get_rng_state())
    if any(q_step.mlp_layers(q) is None for q in qs):
        raise ConfigError("the batched DQN path needs plain MLP Q networks")
    # the networks' parameters become views into row k of one [K, P] tensor: their state_dicts are the seeds'
    net = StackedParams([q.body for q in qs])
    layers = stacked_mlp(net, plain_mlp(qs[0].body))
    if has_target:
        target = StackedParams([t.body for t in targets])
        target_layers = stacked_mlp(target, plain_mlp(targets[0].body))
    else:
        target, targets, target_layers = net, qs, layers
    opt = StackedAdam(net, c.learning_rate, eps=c.optimizer_eps)
    active = np.ones(K, dtype=np.bool_)
    for s in seeds:
        s.buffer = make_replay(s.c, obs_shape, s.rng_replay)
        s.windows = NStepWindows(c.n_envs, c.n_step, c.gamma) if c.n_step > 1 else None

    step, vec_calls, n_updates = 0, 0, 0
    for k, (s, state) in enumerate(zip(seeds, resume_states)):
        if state is None:
            continue
        try:
            qs[k].load_state_dict(state["model"])
            if has_target:
                targets[k].load_state_dict(state["target"])
            opt.row(k).load_state_dict(state["optimizer"])
            restore_rng(state["rng"], {"explore": s.rng_explore, "replay": s.rng_replay})
            torch_states[k] = torch.get_rng_state()
            step, vec_calls, n_updates = int(state["step"]), int(state["vec_calls"]), int(state["n_updates"])
            s.episodes = int(state.get("episodes", 0))
        except (KeyError, RuntimeError, ValueError) as exc:
            raise CheckpointError(f"checkpoint of seed {s.c.seed} does not fit this DQN config: {exc}") from exc
        if "replay" in state:
            s.buffer.load_state_dict(state["replay"])

    # acting: each seed's compiled forward pass over NumPy views of its own row (the single run's kernel)
    acts = [compiled_mlp(q_step.mlp_layers(q)) for q in qs]

    gradient_steps = c.gradient_steps if c.gradient_steps > 0 else c.train_freq * c.n_envs
    target_every = max(c.target_update_interval // c.n_envs, 1)
    huber = c.loss == "huber"
    gamma = np.float32(c.gamma)
    total = c.total_timesteps
    B, G = c.batch_size, gradient_steps
    next_log = (step // c.log_interval + 1) * c.log_interval
    phases: list[tuple] = []
    last_obs = None
    gout = torch.zeros(K, B, n_actions)
    inv_b = 1.0 / B
    for s in seeds:
        s.obs = envs_mod.reset(s.envs, envs_mod.episode_seed(s.c.seed, step)).astype(np.float32, copy=False)

    def state_fn(k: int) -> Callable[[], dict]:
        s = seeds[k]

        def fn() -> dict:
            rng = capture_rng({"explore": s.rng_explore, "replay": s.rng_replay}, torch_global=False)
            rng["torch"] = torch_states[k]
            state = {"model": qs[k].state_dict(), "optimizer": opt.row(k).state_dict(),
                     "step": step, "vec_calls": vec_calls, "n_updates": n_updates, "episodes": s.episodes,
                     "rng": rng, "obs_shape": list(obs_shape), "n_actions": n_actions}
            if has_target:
                state["target"] = targets[k].state_dict()
            if s.run.save_replay:
                state["replay"] = s.buffer.state_dict()
            return state

        return fn

    def online(x: torch.Tensor) -> torch.Tensor:
        return stacked_forward(layers, x)[0]

    def target_in_chunks(x: torch.Tensor, chunk: int = 1024) -> torch.Tensor:
        """Target Q values of ``(K, rows, obs)``, ``chunk`` rows at a time (activations stay in cache)."""
        out = torch.empty(K, x.shape[1], n_actions)
        for i in range(0, x.shape[1], chunk):
            out[:, i:i + chunk] = stacked_forward(target_layers, x[:, i:i + chunk])[0]
        return out

    def train_phase() -> np.ndarray:
        """``G`` batched Adam steps of every seed; returns each seed's sum of TD errors (finite iff all its losses are)."""
        nonlocal n_updates, last_obs
        drawn = [s.buffer.take(s.buffer.sample_indices(B, G)) for s in seeds]
        o_all, a_all, r_all, d_all, o2_all = (torch.from_numpy(np.stack(x)) for x in zip(*drawn))
        a_idx = a_all.unsqueeze(-1)  # (K, G, B, 1)
        tds = torch.empty(K, G, B)
        targets = torch.empty(K, G, B)
        if has_target:
            q_next_all = target_in_chunks(o2_all.reshape(K, G * B, -1)).reshape(K, G, B, n_actions)
            if not c.double:
                targets.copy_(q_learning_target(r_all, d_all, q_next_all))
        for g in range(G):
            o = o_all[:, g]
            if not has_target:
                targets[:, g] = q_learning_target(r_all[:, g], d_all[:, g], online(o2_all[:, g]))
            elif c.double:
                targets[:, g] = double_q_target(r_all[:, g], d_all[:, g], q_next_all[:, g], online(o2_all[:, g]))
            q, inputs = stacked_forward(layers, o)
            td = q.gather(2, a_idx[:, g]).squeeze(2) - targets[:, g]
            tds[:, g] = td
            d = td.clamp(-1.0, 1.0).mul_(inv_b) if huber else td.mul(2.0 * inv_b)
            gout.zero_()
            gout.scatter_(2, a_idx[:, g], d.unsqueeze(2))
            stacked_backward(layers, inputs, gout)
            opt.step(c.max_grad_norm, active)
        n_updates += G
        last_obs = o
        phases.append((tds, targets))
        return tds.sum(dim=(1, 2)).numpy()

    for k, s in enumerate(seeds):
        s.run.start(total, progress=progress and k == 0, start_step=step)
    try:
        while step < total and any(s.active for s in seeds):
            for _ in range(c.train_freq):
                step += c.n_envs
                vec_calls += 1
                for s, act in zip(seeds, acts):
                    if not s.active:
                        continue
                    if step - c.n_envs < c.learning_starts:
                        actions = s.rng_explore.integers(0, n_actions, size=c.n_envs)
                    else:
                        eps = epsilon(s.c, step - c.n_envs, s.episodes)
                        actions = dqn.epsilon_greedy_actions(act, s.obs, eps, n_actions, s.rng_explore)
                    next_obs, rewards, done = step_into_replay(s.envs, s.obs, actions, s.buffer, s.windows, gamma)
                    for ret, length in s.stats.update(rewards, done):
                        s.run.log_episode(step, ret, length)
                        s.episodes += 1
                    s.obs = next_obs
                if has_target and vec_calls % target_every == 0:
                    if c.tau >= 1.0:
                        target.data.copy_(net.data)
                    else:
                        target.data.lerp_(net.data, c.tau)
                if step >= total:
                    break
            if step > c.learning_starts and len(seeds[0].buffer) >= B:
                with torch.no_grad():
                    sums = train_phase()
                for k, s in enumerate(seeds):
                    if s.active and not s.run.check_finite(step, float(sums[k])):
                        stop(k, step, state_fn(k), seeds, active)
            if step >= next_log:
                log_rows(seeds, phases, next_log, step, n_updates, huber, online, last_obs)
                phases.clear()
                next_log = (step // c.log_interval + 1) * c.log_interval
            for k, s in enumerate(seeds):
                if s.active:
                    s.run.maybe_checkpoint(step, state_fn(k))
                    if s.run.should_stop:  # stopped from outside (a signal handler)
                        stop(k, step, state_fn(k), seeds, active)
    finally:
        for s in seeds:
            s.envs.close()
    for k, s in enumerate(seeds):
        if s.active:
            s.result = s.run.finish(step, state_fn(k))
    return [s.result for s in seeds]


def stop(k: int, step: int, state_fn, seeds: list[_Seed], active: np.ndarray) -> None:
    """Seed ``k`` stops alone: its run finishes (keeping its last good checkpoint), its optimizer row freezes."""
    s = seeds[k]
    s.active = False
    active[k] = False
    s.envs.close()
    s.result = s.run.finish(step, state_fn)


def log_rows(seeds, phases, log_step, step, n_updates, huber, online, last_obs) -> None:
    """One statistics row per active seed, with the single run's keys and meanings."""
    if phases:
        tds_all = torch.cat([t for t, _ in phases], dim=1)
        q_all = tds_all + torch.cat([y for _, y in phases], dim=1)
        losses = td_loss(tds_all.reshape(len(seeds), -1), huber).numpy()
        q_means = q_all.mean(dim=(1, 2)).numpy()
        q_max = online(last_obs).max(dim=-1).values.mean(dim=1).numpy()
    for k, s in enumerate(seeds):
        if not s.active:
            continue
        row = {"exploration_rate": epsilon(s.c, step, s.episodes), "n_updates": n_updates,
               "learning_rate": s.c.learning_rate}
        if phases:
            row.update(loss=float(losses[k]), q_mean=float(q_means[k]), q_max=float(q_max[k]))
        s.run.log_scalars(log_step, row)
