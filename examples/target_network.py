"""Why DQN has a target network: the same DQN with and without one, on the same seeds.

CartPole-v1, rl-baselines3-zoo's DQN schedule on a 64-64 network; the only difference is
``target_update_interval``: 10 (the target is copied every 10 steps, so it stays frozen through
each training phase of 128 updates) against 0 (no target network: the online network computes
its own bootstrap targets, which move with every update). Prints, per variant, the mean max-Q
at the end with its range over seeds and each seed's greedy return, and writes
``target_network.png``: mean max_a Q(s, a) on replayed states with its min-max band over seeds
against steps, beside the episode returns.

The same comparison on the command line, one run at a time::

    bellmanrl train dqn --env CartPole-v1 --set target_update_interval=0

Run: ``python examples/target_network.py [--quick] [--seeds 3] [--steps 8000] [--out DIR]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from bellmanrl.deep import target_network_study


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="2 seeds, 2000 steps (seconds)")
    parser.add_argument("--seeds", type=int, default=3, help="number of seeds (0, 1, ...)")
    parser.add_argument("--steps", type=int, default=8000, help="environment steps per run")
    parser.add_argument("--out", type=Path, default=Path("."), help="folder for target_network.png")
    args = parser.parse_args()
    seeds, steps = (2, 2000) if args.quick else (args.seeds, args.steps)
    result = target_network_study.compare_target_networks(range(seeds), steps, eval_episodes=3 if args.quick else 5)
    for line in target_network_study.summary(result):
        print(line)
    print(f"figure: {target_network_study.plot(result, args.out / 'target_network.png')}")


if __name__ == "__main__":
    main()
