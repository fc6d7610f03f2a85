"""``bellmanrl chain NAME|FILE``: n-step and stationary distributions of a Markov chain."""

from __future__ import annotations

import argparse

import numpy as np

from bellmanrl.cli.common import print_json
from bellmanrl.errors import ConfigError

#: Up to this many steps the human output shows every pi_k, one row each.
TABLE_STEPS = 20


def register(subparsers) -> None:
    """Add the ``chain`` command."""
    p = subparsers.add_parser(
        "chain",
        help="distributions of a Markov chain (preset or file)",
        description="Distribution after K steps (pi_K = pi_0 P^K) and the stationary distribution of a Markov chain.",
    )
    p.add_argument("chain", metavar="NAME|FILE", help="a preset (see `bellmanrl envs`) or a JSON/TOML chain file")
    p.add_argument("--initial", metavar="P0,P1,...|STATE",
                   help="initial distribution: probabilities in state order, or one state's label (default: uniform)")
    p.add_argument("--steps", type=int, default=1, metavar="K", help="number of steps K (default 1)")
    p.add_argument("--stationary", action="store_true", help="also print the stationary distribution")
    p.add_argument("--method", choices=("auto", "gth", "iterative"), default="auto",
                   help="stationary solver: gth (exact elimination), iterative (power iteration, residual-certified), "
                        "or auto (gth unless a sparse chain's class is large; default)")
    p.add_argument("--sample", type=int, metavar="N", help="also print a sampled trajectory of N steps")
    p.add_argument("--seed", type=int, default=0, help="seed of --sample (default 0)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object (distribution, stationary, unique, closed_classes, ...)")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr (a status line every 10 s on large chains)")
    p.set_defaults(func=run)


def parse_initial(text: str | None, chain) -> np.ndarray:
    """``--initial``: comma-separated probabilities, or a state label or index (point mass)."""
    if text is None:
        return chain.initial_distribution(None)
    parts = [t.strip() for t in text.split(",") if t.strip()]
    if len(parts) == 1 and (parts[0] in chain.state_labels or not _is_float(parts[0])):
        return chain.initial_distribution(parts[0])  # one state: a point mass
    try:
        values = [float(t) for t in parts]
    except ValueError:
        raise ConfigError(f"--initial expects probabilities like 0.5,0.5,0 or one state label, got {text!r}") from None
    return chain.initial_distribution(values)


def _is_float(t: str) -> bool:
    try:
        float(t)
    except ValueError:
        return False
    return True


def _fmt(row: np.ndarray) -> str:
    return "  ".join(f"{x:8.4f}" for x in row)


def run(args: argparse.Namespace) -> int:
    """Compute and print."""
    from bellmanrl.envs import make_chain

    if args.steps < 0:
        raise ConfigError(f"--steps must be >= 0, got {args.steps}")
    if args.sample is not None and args.sample < 0:
        raise ConfigError(f"--sample must be >= 0, got {args.sample}")
    chain = make_chain(args.chain)
    pi0 = parse_initial(args.initial, chain)
    from bellmanrl.progress import Progress

    # A large chain takes a while: a status line (the phase, the step or iteration, the
    # residual of an iterative stationary solve) every interval, as the other long commands do.
    with Progress(f"chain {args.chain}", unit="step", initial=None, quiet=getattr(args, "quiet", False),
                  heartbeat=True, delay=1.0) as prog:
        prog.update(states=chain.n_states, phase="distribution")
        # Only a short table needs the history; a long run streams to pi_K (one vector of memory).
        shown = list(enumerate(chain.distributions(pi0, args.steps))) if args.steps <= TABLE_STEPS else \
            [(0, pi0), (args.steps, chain.distribution(pi0, args.steps, callback=prog.update))]
        prog.update(phase="stationary")
        st = chain.stationary(method=args.method, callback=lambda k, r: prog.update(k, residual=r))
        labels = list(chain.state_labels)
        traj = None
        if args.sample is not None:
            prog.update(phase="sample")
            traj = chain.sample(args.sample, np.random.default_rng(args.seed), start=pi0)
        prog.close(phase="done")
    if args.json:
        out = {
            "chain": chain.name,
            "states": labels,
            "initial": pi0,
            "steps": args.steps,
            "distribution": shown[-1][1],
            "stationary": st.distribution,
            "unique": st.unique,
            "closed_classes": [[labels[i] for i in g] for g in st.closed_classes],
            "periods": st.periods,
            "residual": st.residual,
            "doubly_stochastic": st.doubly_stochastic,
            "method": st.method,
        }
        if not st.unique:
            out["per_class"] = st.per_class
        if traj is not None:
            out["trajectory"] = [labels[i] for i in traj]
        print_json(out)
        return 0
    print(f"{chain.name}: {len(labels)} states")
    print(f"{'k':>5}  " + "  ".join(f"{s:>8}" for s in labels))
    for k, pi in shown:
        print(f"{k:>5}  {_fmt(pi)}")
    if args.stationary:
        if st.unique:
            print(f"{'pi':>5}  {_fmt(st.distribution)}   (stationary: pi P = pi, sum 1)")
            if st.periods[0] > 1:
                print(f"       the chain has period {st.periods[0]}: pi_k oscillates and need not converge to pi")
        else:
            names = ["{" + ", ".join(labels[i] for i in g) + "}" for g in st.closed_classes]
            print(f"stationary distribution not unique: {len(names)} closed classes {' '.join(names)}; "
                  "every mixture of theirs is stationary:")
            for g, pc in zip(names, st.per_class):
                print(f"{'':>5}  {_fmt(pc)}   (on {g})")
        print(f"       residual ||pi P - pi||_1 = {st.residual:.2e} ({st.method})")
        if st.doubly_stochastic:
            print("       P is doubly stochastic (its columns sum to 1 too): the uniform distribution is stationary")
    if traj is not None:
        print(f"trajectory (seed {args.seed}): " + " ".join(labels[i] for i in traj))
    return 0
