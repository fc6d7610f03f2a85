"""The maintenance section of ``bellmanrl tour``: the policy comparison on one machine."""

from __future__ import annotations

from bellmanrl.tour import TourContext, TourSection


def section(ctx: TourContext) -> TourSection:
    """Compare corrective, preventive, random, optimal and learned maintenance (about 10 s; 3 s quick)."""
    from bellmanrl.maintenance.compare import CompareSettings, compare_policies
    from bellmanrl.maintenance.report import format_table, plot_rows
    from bellmanrl.maintenance.config import load_config

    cfg = load_config("single")
    if ctx.quick:
        settings = CompareSettings(episodes=10, seeds=1, train_episodes=300, seed=ctx.seed)
    else:
        settings = CompareSettings(episodes=40, seeds=2, train_episodes=2000, seed=ctx.seed)
    result = compare_policies(cfg, settings)
    fig = ctx.run_dir / "maintenance_compare.png"
    plot_rows(result, fig)
    best = {r["policy"]: r for r in result["rows"]}
    text = "\n".join(
        [
            "One machine, two components failing at Weibull times (shape 2, scales 4 and 8), one technician.",
            f"The exact model ({result['n_states']} states) is solved by value iteration; learners train on it",
            "and every policy is scored on the same simulated episodes (run `bellmanrl maintenance compare`).",
            "",
            format_table(result),
            "",
            f"Q-learning reaches {100 * best['q-learning']['fraction_of_optimum']:.1f}% of the optimum after "
            f"{settings.train_episodes} episodes; the best age thresholds reach "
            f"{100 * best['preventive-best']['fraction_of_optimum']:.2f}%.",
        ]
    )
    return TourSection(title="Predictive maintenance: policies against the exact optimum", text=text, figures=[fig])
