"""The deep-RL section of ``bellmanrl tour``: DQN and PPO learn CartPole, with learning curves,
and DQN without its target network diverges."""

from __future__ import annotations

import time

import numpy as np

from bellmanrl.tour import TourContext, TourSection


def section(ctx: TourContext) -> TourSection:
    """Train a small DQN (and PPO, when registered) on CartPole-v1, evaluate greedily, plot the curves.

    Budgets are small (about 10 s on an idle two-core machine; DQN gets only 8k steps and learns
    partly, PPO gets 20k and usually reaches the maximum): the point is to see learning
    happen and where the run folder is, not a tuned result (``bellmanrl train --preset zoo``).
    Then the same DQN with and without its target network on 3 seeds of 5000 steps (about 13 s
    with the machine shared, less idle; ``examples/target_network.py`` runs it larger).
    """
    from bellmanrl.deep import dqn
    from bellmanrl.deep.evaluation import BEST_RETURN, plot_learning_curves, run_episodes
    from bellmanrl.deep.registry import get_algorithm
    from bellmanrl.deep.run import Run

    curves, lines = [], []
    dqn_steps = 1_000 if ctx.quick else 8_000
    cfg = dqn.Config(env_id="CartPole-v1", total_timesteps=dqn_steps, seed=ctx.seed, learning_rate=2.3e-3,
                     batch_size=64, buffer_size=dqn_steps, learning_starts=min(1000, dqn_steps // 4),
                     target_update_interval=10, train_freq=256, gradient_steps=64, exploration_fraction=0.16,
                     exploration_final_eps=0.04, hidden=(64, 64))
    jobs = [("DQN", dqn, cfg, "replay, target network, epsilon-greedy, Huber loss; MLP 64-64")]
    ppo = get_algorithm("ppo")
    ppo_steps = 512 if ctx.quick else 20_480
    jobs.append(("PPO", ppo, ppo.Config(env_id="CartPole-v1", total_timesteps=ppo_steps, seed=ctx.seed),
                 "8 envs, clipped surrogate, GAE; MLP 64-64"))
    run_dirs = []
    for label, module, config, what in jobs:
        run_dir = ctx.run_dir / f"deep-{label.lower()}-cartpole"
        t0 = time.perf_counter()
        res = module.train(config, Run(run_dir, algo=module.NAME, config=config, checkpoint_every=0, tensorboard=False))
        seconds = time.perf_counter() - t0
        rets, _ = run_episodes(module.make_policy(res.state, config), "CartPole-v1", 3 if ctx.quick else 5, 10_000)
        curves.append((f"{label} CartPole-v1", res.episode_steps, res.episode_returns))
        first = res.episode_returns[:10].mean() if res.episode_returns.size else float("nan")
        lines.append(f"{label} ({what}): {res.steps} steps in {seconds:.1f} s, {res.episode_returns.size} episodes; "
                     f"mean return of the first 10 {first:.0f}, of the last 10 {res.mean_return(10):.0f}; "
                     f"greedy evaluation on {len(rets)} new episodes {np.mean(rets):.0f} (500 is the maximum).")
        run_dirs.append(run_dir)
    fig = plot_learning_curves(curves, ctx.run_dir / "deep_cartpole.png", window=10,
                               title=f"Deep RL on CartPole-v1 (seed {ctx.seed})", optimum=BEST_RETURN["CartPole-v1"])
    lines.append("Run folders (config, episodes.csv, checkpoint): " + ", ".join(str(d) for d in run_dirs))
    lines.append("Try: bellmanrl train dqn --env CartPole-v1 --preset zoo   then   bellmanrl evaluate RUN_DIR")

    # The lecture's reason for the target network: the same DQN, same seeds, with and without one.
    from bellmanrl.deep import target_network_study

    t0 = time.perf_counter()
    study = target_network_study.compare_target_networks(range(2 if ctx.quick else 3), 1_500 if ctx.quick else 5_000, eval_episodes=3)
    lines.append(f"Why DQN has a target network ({time.perf_counter() - t0:.1f} s; the same seeds, "
                 f"target_update_interval 10 against 0):")
    lines += ["  " + line for line in target_network_study.summary(study)]
    lines.append("  More seeds and steps: python examples/target_network.py")
    fig_target = target_network_study.plot(study, ctx.run_dir / "deep_target_network.png")
    return TourSection(title="Deep RL: DQN and PPO learn CartPole", text="\n".join(lines), figures=[fig, fig_target])
