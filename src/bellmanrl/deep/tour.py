"""The deep-RL section of ``bellmanrl tour``: a small DQN learns CartPole, with its learning curve."""

from __future__ import annotations

import time

import numpy as np

from bellmanrl.tour import TourContext, TourSection


def section(ctx: TourContext) -> TourSection:
    """Train a small DQN on CartPole-v1 (about 15 s), evaluate it greedily, plot its learning curve."""
    from bellmanrl.deep import dqn
    from bellmanrl.deep.evaluation import plot_learning_curves, run_episodes
    from bellmanrl.deep.run import Run

    steps = 2_000 if ctx.quick else 15_000
    cfg = dqn.Config(env_id="CartPole-v1", total_timesteps=steps, seed=ctx.seed, learning_rate=2.3e-3, batch_size=64,
                     buffer_size=steps, learning_starts=min(1000, steps // 4), target_update_interval=10,
                     train_freq=256, gradient_steps=128, exploration_fraction=0.16, exploration_final_eps=0.04,
                     hidden=(64, 64))
    t0 = time.perf_counter()
    run_dir = ctx.run_dir / "deep-dqn-cartpole"
    res = dqn.train(cfg, Run(run_dir, algo="dqn", config=cfg, checkpoint_every=0, tensorboard=False))
    seconds = time.perf_counter() - t0
    rets, _ = run_episodes(dqn.make_policy(res.state, cfg), cfg.env_id, 3 if ctx.quick else 5, 10_000)
    fig = plot_learning_curves([("DQN CartPole-v1", res.episode_steps, res.episode_returns)],
                               ctx.run_dir / "deep_dqn_cartpole.png", window=10,
                               title=f"DQN on CartPole-v1, {steps} steps (seed {ctx.seed})")
    first = res.episode_returns[:10].mean() if res.episode_returns.size else float("nan")
    text = (
        f"DQN (replay, target network, epsilon-greedy, Huber loss; MLP 64-64) trained on CartPole-v1 for "
        f"{steps} steps in {seconds:.1f} s: {res.episode_returns.size} episodes, mean return of the first 10 "
        f"{first:.0f}, of the last 10 {res.mean_return(10):.0f} (500 is the maximum).\n"
        f"Greedy evaluation on {len(rets)} new episodes: mean return {np.mean(rets):.0f}.\n"
        f"Run folder with checkpoint and logs: {run_dir}\n"
        f"Try: bellmanrl train dqn --env CartPole-v1 --preset zoo   then   bellmanrl evaluate RUN_DIR"
    )
    return TourSection(title="Deep RL: DQN learns CartPole", text=text, figures=[fig])
