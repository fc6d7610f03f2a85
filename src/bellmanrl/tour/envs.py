"""Tour section: Markov chains first, then environments that carry their exact model.

Shows the lecture's weather chain converging to its stationary distribution, checks that
bellmanrl's FrozenLake equals Gymnasium's ``FrozenLake-v1`` array for array, and that the
environment's sampled steps follow the model's probabilities.
"""

from __future__ import annotations

import numpy as np

from bellmanrl.tour import TourContext, TourSection


def section(ctx: TourContext) -> TourSection:
    """Weather chain pi_k -> pi; FrozenLake model == Gymnasium's; sampled frequencies match P."""

    from bellmanrl.envs import list_envs, make, make_chain, make_mdp
    from bellmanrl.viz.figure import new_figure, save_figure

    lines = []
    chain = make_chain("Weather")
    steps = 10
    seq = chain.distributions("sunny", steps)
    st = chain.stationary()
    lines.append(f"Weather chain {chain.state_labels}: starting sunny,")
    for k in (1, 2, 3, steps):
        lines.append(f"  pi_{k:<2} = {np.array2string(seq[k], precision=4)}")
    lines.append(f"  stationary pi = {np.array2string(st.distribution, precision=4)} (pi P = pi, unique: {st.unique})")
    fig = new_figure(5.0, 3.2)
    ax = fig.add_subplot()
    for i, lab in enumerate(chain.state_labels):
        line = ax.plot(range(steps + 1), seq[:, i], marker=".", label=lab)[0]
        ax.axhline(st.distribution[i], color=line.get_color(), linestyle=":", linewidth=1)
    ax.set_xlabel("step k")
    ax.set_ylabel("P(state at step k)")
    ax.set_title("Weather chain: pi_k = pi_0 P^k approaches the stationary pi (dotted)", fontsize=8)
    ax.legend(fontsize=8)
    figures = [save_figure(fig, ctx.run_dir / "chain_weather.png")]

    same = True
    for name in ("4x4", "8x8"):
        for slippery in (True, False):
            theirs = make_mdp("FrozenLake-v1", map_name=name, is_slippery=slippery)  # Gymnasium's P table
            ours = make_mdp("bellmanrl/FrozenLake-v0", map_name=name, is_slippery=slippery)
            same &= np.allclose(theirs.P_dense(), ours.P_dense(), atol=1e-15) and np.array_equal(theirs.R_dense(), ours.R_dense())
    lines.append(f"FrozenLake model equals Gymnasium's FrozenLake-v1 (4x4, 8x8, slippery or not): {same}")

    env = make("bellmanrl/FrozenLake-v0").unwrapped
    env.reset(seed=ctx.seed)
    n = 2000 if ctx.quick else 20000
    counts = np.zeros(16)
    for _ in range(n):
        env.s = 14
        counts[env.step(2)[0]] += 1
    P = env.mdp.P_dense()[14, 2]
    lines.append(f"{n} sampled steps from state 14 moving right: frequencies {np.round(counts[[10, 14, 15]] / n, 3).tolist()}"
                 f" vs model {np.round(P[[10, 14, 15]], 3).tolist()} (to 10, 14, goal 15)")

    shot = make("bellmanrl/FrozenLake-v0", map_name="8x8", render_mode="rgb_array")
    shot.reset(seed=ctx.seed)
    fig = new_figure(3.2, 3.4)
    ax = fig.add_subplot()
    ax.imshow(shot.render())
    ax.set_axis_off()
    ax.set_title("FrozenLake 8x8 as env.render() draws it", fontsize=8)
    figures.append(save_figure(fig, ctx.run_dir / "frozenlake_8x8.png"))
    lines.append(f"{len(list_envs())} environments and chains registered (`bellmanrl envs` lists them).")
    return TourSection("Markov chains and environments with exact models", "\n".join(lines), figures)
