"""The experiments section of ``bellmanrl tour``: a small Optuna study and a seed comparison."""

from __future__ import annotations

from bellmanrl.tour import TourContext, TourSection


def section(ctx: TourContext) -> TourSection:
    """Tune Q-learning on FrozenLake for a few trials, then compare it with SARSA over seeds."""
    from bellmanrl.experiments.compare import Entry, compare
    from bellmanrl.experiments.algorithms import config_fields
    from bellmanrl.experiments.objectives import ObjectiveSpec
    from bellmanrl.experiments.spaces import default_space
    from bellmanrl.experiments.tune import tune

    env = "bellmanrl/FrozenLake-v0"
    trials, seeds, episodes = (3, 2, 200) if ctx.quick else (12, 3, 1500)
    spec = ObjectiveSpec("q-learning", env, seeds=seeds, base_seed=ctx.seed, episodes=episodes)
    space = default_space("q-learning", config_fields("q-learning"))
    study = tune(spec, space, trials, run_dir=ctx.run_dir / "tune", seed=ctx.seed)
    best = study.best_params or {}
    entries = [Entry("q-learning (defaults)", "q-learning"), Entry("q-learning (tuned)", "q-learning", best), Entry("sarsa", "sarsa")]
    cmp = compare(entries, ObjectiveSpec("q-learning", env, seeds=seeds + 2, base_seed=ctx.seed, episodes=episodes),
                  run_dir=ctx.run_dir / "compare")
    lines = [
        f"Optuna study: {trials} trials of q-learning on {env} ({seeds} seeds x {episodes} episodes each),",
        "scored by the exact success probability of each seed's greedy policy (optimum 14/17 = 0.824).",
        f"best trial {study.best_number}: {study.best_value:.3f} with "
        + ", ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in best.items()),
        "",
        *cmp.summary.splitlines()[2:2 + 2 + len(entries)],
        "",
        "Try: bellmanrl tune q-learning bellmanrl/Maintenance-v0 --trials 32 --jobs 2",
        "     bellmanrl compare q-learning,sarsa,double-q bellmanrl/FrozenLake-v0 --seeds 10 [--backend ray]",
    ]
    figures = [p for p in (*study.files, *cmp.files) if p.suffix == ".png"]
    return TourSection("Experiments: tuning with Optuna, comparing over seeds", "\n".join(lines), figures)
