"""Evaluate, record and plot trained runs.

* :func:`evaluate` runs the policy of a run folder's checkpoint for N episodes and reports the
  mean return, its standard deviation and a 95% confidence interval of the mean
  (Student t, ``n - 1`` degrees of freedom).
* :func:`record` renders one episode to a GIF (or MP4 when imageio's ffmpeg plugin is there)
  and reports the frames rendered and the frames the file holds.
* :func:`plot_learning_curves` draws return against environment steps, several runs overlaid;
  runs sharing a label are averaged on a common step grid with a 95% interval across runs,
  clipped to the returns seen, never across a resume gap, with the best possible return
  (:data:`BEST_RETURN`) as a line where the environment fixes it.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from bellmanrl.errors import ConfigError
from bellmanrl.stats import mean_band, moving_average, t_half_width


def summarize_returns(returns: Sequence[float]) -> dict:
    """``mean``, ``std`` (population, as SB3 reports), ``ci95`` [low, high] of the mean, ``returns``."""
    r = np.asarray(returns, dtype=np.float64)
    n = r.size
    if n == 0:
        raise ConfigError("no episodes to summarize")
    mean = float(r.mean())
    half = float(t_half_width(r))
    return {"mean": mean, "std": float(r.std()), "ci95": [mean - half, mean + half], "episodes": int(n),
            "returns": r.tolist()}


def run_episodes(act: Callable[[np.ndarray, bool], np.ndarray], env_id: str, episodes: int, seed: int,
                 deterministic: bool = True, env_fn: Callable | None = None, max_steps: int | None = None,
                 prepare: bool = True) -> tuple[list[float], list[int]]:
    """Returns and lengths of ``episodes`` episodes (episode i reset with seed ``seed + i``).

    ``act`` sees each observation as a batch of one, prepared as a deep agent's were in training
    (:func:`~bellmanrl.deep.envs.prepare_observations`); ``prepare=False`` hands it the raw
    observation (tabular agents key their tables by it).
    """
    from bellmanrl.deep.envs import make_env, prepare_observations
    from bellmanrl.envs import make

    if env_fn is not None:
        env = prepare_observations(make(env_fn)) if prepare else make(env_fn)
    else:
        env = make_env(env_id) if prepare else make(env_id)
    rets, lens = [], []
    try:
        for i in range(episodes):
            obs, _ = env.reset(seed=int(seed) + i)
            total, n, done = 0.0, 0, False
            while not done:
                action = act(np.asarray(obs)[None] if prepare else [obs], deterministic)[0]
                obs, r, term, trunc, _ = env.step(action.item() if np.ndim(action) == 0 else action)
                total += float(r)
                n += 1
                done = term or trunc or (max_steps is not None and n >= max_steps)
            rets.append(total)
            lens.append(n)
    finally:
        env.close()
    return rets, lens


def evaluate(run_dir: str | Path, episodes: int = 20, deterministic: bool = True, seed: int | None = None,
             env_kwargs: dict | None = None, gym_packages=()) -> dict:
    """Evaluate the checkpoint of ``run_dir``; seeds default to ``config.seed + 10_000`` onward
    (episodes the agent did not train on). ``env_kwargs`` override the run's environment
    arguments, ``gym_packages`` are imported first."""
    from bellmanrl.deep.run import load_run

    module, config, state = load_run(run_dir)
    config = with_env_overrides(config, env_kwargs, gym_packages)
    return evaluate_state(module, config, state, episodes, deterministic, seed)


def evaluate_state(module, config, state: dict, episodes: int = 20, deterministic: bool = True,
                   seed: int | None = None, env_fn: Callable | None = None) -> dict:
    """The record :func:`evaluate` returns, for a checkpoint ``state`` of ``module`` held in memory.

    ``env_fn`` (a zero-argument factory) replaces building the environment from
    ``config.env_id``: a Python agent trained on an environment instance evaluates on it.
    """
    from bellmanrl.deep.envs import env_fn_for, prepare_observations
    from bellmanrl.envs import make

    if episodes < 1:
        raise ConfigError(f"--episodes must be >= 1, got {episodes}")
    probe = env_fn_for(config)() if env_fn is None else prepare_observations(make(env_fn))
    try:
        check_fits(state, probe)
    finally:
        probe.close()
    act = module.make_policy(state, config)
    seed = config.seed + 10_000 if seed is None else seed
    rets, lens = run_episodes(act, config.env_id, episodes, seed, deterministic, env_fn=env_fn or env_fn_for(config))
    out = summarize_returns(rets)
    out.update(algo=module.NAME, env_id=config.env_id, step=int(state["step"]), deterministic=deterministic,
               lengths=lens, seed=seed)
    env = make(env_fn) if env_fn is not None else None
    try:
        exact = exact_report(act, config, env=env)
    finally:
        if env is not None:
            env.close()
    if exact is not None:
        out["exact"] = exact
    return out


def check_fits(state: dict, env) -> None:
    """Refuse, in one line, an environment whose (prepared) spaces differ from those the
    checkpoint's network was built for (say, an ``--env-kwarg`` that changes the map size)."""
    shape = tuple(int(d) for d in env.observation_space.shape or ())
    want = state.get("obs_shape")
    if want is None and isinstance(state.get("spaces"), dict):
        sp = state["spaces"]
        want = sp["image"] if sp.get("image") else [sp["obs_dim"]]
        shape = shape if sp.get("image") else (int(np.prod(shape)),)
    if want is not None and tuple(int(d) for d in want) != shape:
        raise ConfigError(f"this environment's observations have shape {shape}, the agent was trained on "
                          f"{tuple(int(d) for d in want)}: evaluate it on the environment it was trained on")
    n = state.get("n_actions")
    if n is None and isinstance(state.get("spaces"), dict) and state["spaces"].get("discrete"):
        n = state["spaces"]["act_dim"]
    n_env = getattr(env.action_space, "n", None)
    if n is not None and n_env is not None and int(n) != int(n_env):
        raise ConfigError(f"this environment has {int(n_env)} actions, the agent was trained on {int(n)}")


def exact_report(act: Callable[[np.ndarray, bool], np.ndarray], config, env=None) -> dict | None:
    """The exact value of a deep agent's greedy policy where its environment carries a model.

    For an environment with ``Discrete`` observations over the states of its exact model
    (FrozenLake, the grids, Taxi, CliffWalking, ``Maintenance-v0``), the agent acts
    greedily on every state's (one-hot) observation; that policy is evaluated exactly under
    the problem's own discount and compared with the optimum
    (:func:`~bellmanrl.tabular.exact.compare_with_optimum`). ``None`` when there is no such model.
    """
    from gymnasium import spaces

    from bellmanrl.deep.envs import prepare_observations
    from bellmanrl.envs import make, model_of

    own = env is None
    if own:
        env = make(config.env_id, gym_packages=tuple(getattr(config, "gym_packages", ()) or ()),
                   **dict(getattr(config, "env_kwargs", None) or {}))
    try:
        found = model_of(env)
        obs_space = env.observation_space
        if found is None or not isinstance(obs_space, spaces.Discrete) or int(obs_space.n) != found.mdp.n_states:
            return None
        mdp = found.mdp
        # One observation per state, prepared as the agent saw them in training (one-hot).
        prepared = prepare_observations(env)
        from gymnasium.spaces.utils import flatten

        if tuple(prepared.observation_space.shape) != tuple(flatten(obs_space, 0).shape):
            return None
        policy = np.empty(mdp.n_states, dtype=np.int64)
        for lo in range(0, mdp.n_states, 1024):  # in chunks: one-hot rows of a large model add up
            states = range(lo, min(lo + 1024, mdp.n_states))
            obs = np.stack([flatten(obs_space, s) for s in states]).astype(np.float32)
            policy[lo:lo + len(obs)] = np.asarray(act(obs, True), dtype=np.int64).reshape(-1)
    finally:
        if own:
            env.close()
    from bellmanrl.tabular.exact import compare_with_optimum  # only here: it imports the tabular family

    return compare_with_optimum(mdp, policy)


def with_env_overrides(config, env_kwargs: dict | None = None, gym_packages=()):
    """``config`` with extra environment arguments (typed for its env) and gym packages."""
    import dataclasses

    if not env_kwargs and not gym_packages:
        return config
    from bellmanrl.envs.resolve import typed_kwargs

    packages = tuple(dict.fromkeys([*config.gym_packages, *gym_packages]))
    kwargs = {**config.env_kwargs, **typed_kwargs(config.env_id, dict(env_kwargs or {}), packages)}
    return dataclasses.replace(config, env_kwargs=kwargs, gym_packages=packages)


def record(run_dir: str | Path, out: str | Path, deterministic: bool = True, seed: int | None = None,
           max_steps: int = 1000, fps: int = 30, env_kwargs: dict | None = None, gym_packages=()) -> dict:
    """Render one episode of ``run_dir``'s policy to ``out`` (``.gif``, or ``.mp4`` with ffmpeg)."""
    import imageio.v2 as imageio

    from bellmanrl.deep.envs import make_env
    from bellmanrl.deep.run import load_run

    from bellmanrl.paths import VIDEO_SUFFIXES, check_output_file

    out = check_output_file(out, "--out", VIDEO_SUFFIXES)
    suffix = out.suffix.lower()
    if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not 0 < fps <= 1000:
        raise ConfigError(f"--fps must be a number in (0, 1000], got {fps}")
    if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
        raise ConfigError(f"--max-steps must be an integer >= 1, got {max_steps}")
    if suffix == ".mp4" and importlib.util.find_spec("imageio_ffmpeg") is None:  # checked before any episode runs
        raise ConfigError("writing MP4 needs the imageio-ffmpeg package (pip install imageio-ffmpeg); "
                          "write a .gif instead")
    module, config, state = load_run(run_dir)
    config = with_env_overrides(config, env_kwargs, gym_packages)
    act = module.make_policy(state, config)
    env = make_env(config.env_id, render_mode="rgb_array", env_kwargs=dict(getattr(config, "env_kwargs", None) or {}),
                   gym_packages=tuple(getattr(config, "gym_packages", ()) or ()))
    seed = config.seed + 10_000 if seed is None else seed
    frames = []
    try:
        obs, _ = env.reset(seed=int(seed))
        frames.append(env.render())
        _check_frames_memory(np.asarray(frames[0]), max_steps)
        total, n, done = 0.0, 0, False
        while not done and n < max_steps:
            action = act(np.asarray(obs)[None], deterministic)[0]
            obs, r, term, trunc, _ = env.step(action.item() if np.ndim(action) == 0 else action)
            total += float(r)
            n += 1
            done = term or trunc
            frames.append(env.render())
    finally:
        env.close()
    out.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".gif":
        imageio.mimsave(out, frames, duration=1000.0 / fps, loop=0)
    else:
        imageio.mimsave(out, frames, fps=fps, macro_block_size=2)  # keep the frame size (even sides)
    return {"out": str(out), "frames": len(frames), "frames_written": frames_in_file(out), "return": total,
            "length": n}


def _check_frames_memory(first: np.ndarray, max_steps: int) -> None:
    """Refuse an episode whose frames could not all be held: they stay in memory until the file is
    written, and the writer makes a copy of each (palette conversion, encoding)."""
    from bellmanrl.resources import check_memory

    shape = "x".join(str(d) for d in first.shape[:2][::-1]) or "scalar"
    check_memory(2.0 * first.nbytes * (max_steps + 1),
                 f"record --max-steps {max_steps} (up to {max_steps + 1} frames of {shape} pixels, held until written)")


def frames_in_file(path: str | Path) -> int:
    """How many frames an animation file holds, read back from the file.

    A GIF writer merges identical consecutive frames (adding up their durations), so the
    file can hold fewer frames than were rendered; this is the count a viewer steps through.
    """
    import imageio.v3 as iio

    return sum(1 for _ in iio.imiter(path))


#: The highest return an episode can reach, where the environment fixes it: CartPole pays 1 per
#: step up to its time limit, so a perfect policy returns exactly the limit.
BEST_RETURN = {"CartPole-v0": 200.0, "CartPole-v1": 500.0}


def _gaps(steps: np.ndarray, breaks: Sequence[int]) -> list[tuple[float, float]]:
    """``(last episode end before, first episode end after)`` around every resume step in ``breaks``.

    Episodes in progress when a run was checkpointed are never logged, so nothing is known
    between these two points and a curve must not be drawn across them.
    """
    out = []
    for b in breaks:
        before, after = steps[steps <= b], steps[steps > b]
        if before.size and after.size:
            out.append((float(before[-1]), float(after[0])))
    return out


def _broken(x: np.ndarray, y: np.ndarray, gaps: list[tuple[float, float]]) -> tuple[np.ndarray, np.ndarray]:
    """``x, y`` with a NaN point inside every gap, so Matplotlib lifts the pen there."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    for lo, hi in gaps:
        k = int(np.searchsorted(x, hi))
        x, y = np.insert(x, k, (lo + hi) / 2), np.insert(y, k, np.nan)
    return x, y


def plot_learning_curves(curves: Sequence[tuple], out: str | Path, window: int = 20,
                         title: str = "Learning curves", optimum: float | None = None) -> Path:
    """Plot ``(label, steps, returns)`` or ``(label, steps, returns, resume_steps)`` curves into
    ``out`` (PNG/SVG/PDF by suffix).

    Curves with the same label (seeds of one setting) are drawn as their mean on a common step
    grid with a shaded 95% interval across runs (t interval), each run faintly behind it. The
    band stays within the returns the runs saw (and below ``optimum``), and no line crosses a
    resume gap (the steps between the last episode logged before a resume and the first one
    after). ``optimum``, the best return the environment allows (:data:`BEST_RETURN`), is
    drawn as a dashed line.
    """
    from bellmanrl.viz.figure import new_figure

    groups: dict[str, list[tuple[np.ndarray, np.ndarray, list]]] = {}
    raw_low, raw_high = np.inf, -np.inf
    for label, steps, rets, *rest in curves:
        if len(steps):
            steps = np.asarray(steps, dtype=float)
            rets = np.asarray(rets, dtype=float)
            raw_low, raw_high = min(raw_low, float(rets.min())), max(raw_high, float(rets.max()))
            gaps = _gaps(steps, rest[0] if rest else ())
            groups.setdefault(label, []).append((steps, moving_average(rets, window, mode="trailing"), gaps))
    if not groups:
        raise ConfigError("no finished episodes to plot")
    high = raw_high if optimum is None else min(raw_high, float(optimum))
    fig = new_figure(7, 4.2, layout="tight")
    ax = fig.add_subplot()
    for k, (label, runs) in enumerate(groups.items()):
        color = f"C{k % 10}"
        if len(runs) == 1:
            s, r, gaps = runs[0]
            ax.plot(*_broken(s, r, gaps), color=color, label=label)
            continue
        end = min(s[-1] for s, _, _ in runs)
        start = max(s[0] for s, _, _ in runs)
        grid = np.linspace(start, end, 200)
        ys = np.stack([np.interp(grid, s, r) for s, r, _ in runs])
        for s, r, gaps in runs:
            ax.plot(*_broken(s, r, gaps), color=color, alpha=0.2, lw=0.8)
            for lo, hi in gaps:  # the mean is unknown where any run has no episodes
                ys[:, (grid > lo) & (grid < hi)] = np.nan
        m, lo, hi = mean_band(ys, lower=raw_low, upper=high)
        ax.plot(grid, m, color=color, label=f"{label} (mean of {len(runs)})")
        ax.fill_between(grid, lo, hi, color=color, alpha=0.25, lw=0)
    if optimum is not None:
        ax.axhline(float(optimum), color="k", ls="--", lw=1, label=f"best possible return ({float(optimum):g})")
    ax.set_xlabel("environment steps")
    ax.set_ylabel(f"episode return (mean of last {window})" if window > 1 else "episode return")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    return out


def run_info(run_dir: str | Path) -> dict:
    """What a plot needs to know of a run: ``algo``, ``env_id`` and ``seed`` from its config
    (None where the folder has no readable config), and ``label`` = ``"algo env"``."""
    from bellmanrl.deep.run import read_run_config

    try:
        data = read_run_config(run_dir)
    except (FileNotFoundError, OSError):
        return {"algo": None, "env_id": None, "seed": None, "label": Path(run_dir).name}
    cfg = data.get("config", {})
    algo, env_id = data.get("algo"), cfg.get("env_id")
    label = f"{algo or '?'} {env_id or ''}".strip()
    return {"algo": algo, "env_id": env_id, "seed": cfg.get("seed"), "label": label}
