"""The maintenance comparison as people read it: an aligned text table and a bar chart."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["format_table", "plot_rows"]


def format_table(result: dict[str, Any]) -> str:
    """The comparison as an aligned text table."""
    single = result["n_machines"] == 1
    width = max([16] + [len(r["policy"]) for r in result["rows"]])
    head = f"{'policy':{width}s} {'return (95% CI)':>18s}"
    if single:
        head += f" {'exact':>7s} {'of opt':>6s}"
    head += f" {'reward (95% CI)':>18s} {'avail':>6s} {'breakd':>6s} {'maint':>6s} {'1-eta':>6s} {'invalid':>7s}"
    lines = [
        f"{result['env']}: {result['seeds']} seed(s) x {result['episodes']} episodes of {result['horizon']} steps; "
        f"return = sum gamma^t r_t with gamma = {result['gamma']} (the objective)",
        head,
        "-" * len(head),
    ]
    for r in result["rows"]:
        line = f"{r['policy']:{width}s} {r['mean_return']:8.3f} +- {r['return_ci95']:6.3f}"
        if single:
            ex = "" if r["exact_return"] is None else f"{r['exact_return']:.3f}"
            fr = "" if r["fraction_of_optimum"] is None else f"{100 * r['fraction_of_optimum']:.1f}%"
            line += f" {ex:>7s} {fr:>6s}"
        eta = "-" if r["mean_one_minus_eta"] is None else f"{r['mean_one_minus_eta']:.3f}"
        line += (
            f" {r['mean_reward']:8.2f} +- {r['ci95']:6.2f} {r['availability']:6.3f} {r['breakdowns']:6.1f}"
            f" {r['maintenances']:6.1f} {eta:>6s} {r['invalid_actions']:7.1f}"
        )
        lines.append(line)
    notes = [f"  {r['policy']}: {r['note']}" for r in result["rows"] if r.get("note")]
    if notes:
        lines += ["notes:"] + notes
    if single:
        lines.append(f"optimum v*(s0) = {result['optimal_value']:.4f} on the exact model ({result['n_states']} states)")
    return "\n".join(lines)


def plot_rows(result: dict[str, Any], path) -> None:
    """Bar chart of the discounted return (95% CI) and availability per policy."""
    from bellmanrl.viz.figure import new_figure

    rows = result["rows"]
    names = [r["policy"] for r in rows]
    fig = new_figure(11, 4, layout="tight")
    axes = fig.subplots(1, 2)
    y = np.arange(len(rows))
    axes[0].barh(y, [r["mean_return"] for r in rows], xerr=[r["return_ci95"] for r in rows], color="tab:blue", alpha=0.8)
    if result["n_machines"] == 1:
        axes[0].axvline(result["optimal_value"], color="k", ls="--", lw=1, label="exact optimum")
        axes[0].legend(loc="lower left", bbox_to_anchor=(0.0, 1.0), frameon=False, fontsize=9)
    axes[0].set_yticks(y, names)
    axes[0].invert_yaxis()
    axes[0].set_xlabel(f"discounted return (gamma = {result['gamma']}), 95% CI")
    axes[1].barh(y, [r["availability"] for r in rows], color="tab:green", alpha=0.8)
    axes[1].set_yticks(y, names)
    axes[1].invert_yaxis()
    axes[1].set_xlim(0, 1)
    axes[1].set_xlabel("availability (share of machine-steps working)")
    fig.suptitle(f"{result['env']}: policies compared on the same {result['seeds']} x {result['episodes']} episodes")
    fig.savefig(path, dpi=110)
