"""``bellmanrl envs``: every environment, parallel environment and chain preset, one line each, with what
each environment offers and what each tabular algorithm needs of one."""

from __future__ import annotations

import argparse

from bellmanrl.cli.common import print_json

#: What an environment can offer a tabular learner, in the words ``AlgorithmSpec.needs`` uses.
OFFERS_HELP = {
    "episodic": "has terminal states; an algorithm that needs episodes learns when one ends (a time limit ends one too)",
    "start-state": "resettable to a chosen state: reset(options={'state': s}) (exploring starts)",
    "model": "carries its exact model (compiled fast path, exact answers to compare with)",
    "deterministic": "one outcome per state and action (what a Dyna agent's learned model assumes)",
}


def register(subparsers) -> None:
    """Add the ``envs`` command."""
    p = subparsers.add_parser("envs", help="list environments, Markov-chain presets and what each algorithm needs",
                              description="List every registered environment and Markov-chain preset, what each "
                              "environment offers (an exact model, episodes, a settable start state) and what each "
                              "tabular algorithm needs.")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object: {envs: [{id, description, offers}], algorithms: [{name, kind, needs, "
                   "compiled, summary}]}")
    p.set_defaults(func=run)


def offers(env_id: str) -> list[str] | None:
    """What a registered environment offers (see :data:`OFFERS_HELP`); None when it is not one of ours."""
    from bellmanrl.envs import ENV_SPECS, make_mdp
    from bellmanrl.envs.tabular_env import TabularEnv

    spec = ENV_SPECS.get(env_id)
    if spec is None:
        return None
    if spec.mdp_factory is None:
        return []
    import gymnasium

    out = []
    try:
        mdp = make_mdp(env_id)
    except Exception:  # noqa: BLE001 - a model that cannot be built with defaults: list the env without tags
        return []
    if mdp.terminal.any():
        out.append("episodic")
    entry = gymnasium.envs.registration.registry[env_id].entry_point
    cls = gymnasium.envs.registration.load_env_creator(entry) if isinstance(entry, str) else entry
    if isinstance(cls, type) and issubclass(cls, TabularEnv):
        out.append("start-state")
    if mdp.P_csr.nnz == mdp.n_states * mdp.n_actions:
        out.append("deterministic")
    out.append("model")
    return out


def run(args: argparse.Namespace) -> int:
    """Print the list."""
    from bellmanrl.envs import list_envs
    from bellmanrl.tabular import ALGORITHM_SPECS

    rows = list_envs()
    tags = {i: offers(i) for i, _ in rows}
    algos = [{"name": s.name, "kind": s.kind, "needs": list(s.needs), "compiled": s.fast, "summary": s.summary}
             for s in ALGORITHM_SPECS.values()]
    if args.json:
        print_json({"envs": [{"id": i, "description": d, "offers": tags[i]} for i, d in rows],
                    "algorithms": algos})
        return 0
    width = max(len(i) for i, _ in rows)
    for env_id, desc in rows:
        t = tags[env_id]
        print(f"{env_id:<{width}}  {desc}" + (f"  [{', '.join(t)}]" if t else ""))
    print()
    print("tabular algorithms (learn / predict) and what they need of an environment:")
    w = max(len(a["name"]) for a in algos)
    for a in algos:
        path = "compiled on a model" if a["compiled"] else "generic path only"
        needs = ", ".join(a["needs"]) or "-"
        print(f"  {a['name']:<{w}}  {a['kind']:<10}  needs {needs:<25}  {path}")
    for k, v in OFFERS_HELP.items():
        print(f"  {k}: {v}")
    return 0
