"""Many seeds at once against Stable-Baselines3: whole processes, timed on both sides, in one run.

Every figure is the wall time of a whole process, as a user lives it -- from ``python -m
bellmanrl train ...`` (or a Python process that imports SB3, trains and saves the model)
starting, imports included, to its exit with the checkpoint written. Both sides use
rl-baselines3-zoo's hyperparameters (the ``zoo`` presets), one torch thread a process
(``OMP_NUM_THREADS=1`` and ``torch.set_num_threads(1)``), no TensorBoard. Policies are evaluated
afterwards, outside the clock: 20 deterministic episodes with seeds 10000-10019 for every seed of
either library.

Cases (``--only`` picks some, comma separated):

* ``dqn-cartpole-10``  DQN CartPole-v1 50k: ``--seeds 10`` vs one SB3 seed (goal: <= 1x its time;
  mean evaluation over the 10 seeds >= SB3's over its seeds, ``--sb3-seeds`` of them, default 10)
* ``ppo-cartpole-10``  PPO CartPole-v1 100k: ``--seeds 10`` vs one SB3 seed (goal: <= 1x; every seed
  >= 475, or the mean over seeds >= SB3's)
* ``dqn-lunar-5``      DQN LunarLander-v3 100k: ``--seeds 5`` vs two SB3 seeds one after the other
* ``single``           one seed, whole process, PPO and DQN CartPole vs SB3 (goal: >= 3x)
* ``scaling``          DQN CartPole-v1 50k, 2 seeds with ``--workers 1`` vs ``--workers 2``

Usage::

    python benchmarks/bench_seeds.py --json docs/benchmarks/data/seeds.json
    python benchmarks/bench_seeds.py --only single,scaling
    python benchmarks/bench_seeds.py --quick            # tiny budgets: checks that it runs

``--json`` keeps the rows of cases not run this time from the file it updates (each row names
the time it was measured and the load average then).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from _record import BenchmarkRecord, _load, _now

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))  # this checkout's bellmanrl, in the subprocesses too (_env)
EVAL_SEED, EVAL_EPISODES = 10_000, 20
CASES = ("dqn-cartpole-10", "ppo-cartpole-10", "single", "scaling", "dqn-lunar-5")

SB3_SCRIPT = r"""
import sys
import torch
torch.set_num_threads(1)
sys.path.insert(0, sys.argv[6])
algo, env_id, steps, seed, out = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
if algo == "dqn":
    from bench_deep import sb3_dqn
    model = sb3_dqn(env_id, seed)
else:
    from bench_deep_ppo import sb3_ppo
    model = sb3_ppo(seed, env_id)
model.learn(steps)
model.save(out)
"""


def _env() -> dict:
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "src"), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return env


#: CPU seconds (user + system) of every timed process, summed over its workers, by command: on a
#: loaded machine wall time says how long a user waits, CPU time how much work each side did.
CPU: dict[str, float] = {}


def _timed(cmd: list[str]) -> float:
    """Wall seconds of a whole process (start to exit); a failure stops the benchmark with its output."""
    import resource

    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=_env(), cwd=ROOT, capture_output=True, text=True)
    seconds = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    CPU[" ".join(cmd)] = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if proc.returncode not in (0, 1):  # 1: a seed stopped early (reported by its evaluation)
        sys.exit(f"failed ({proc.returncode}): {' '.join(cmd)}\n{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}")
    return seconds


def last_cpu() -> float:
    """CPU seconds of the process timed last."""
    return round(list(CPU.values())[-1], 1)


def ours(algo: str, env_id: str, steps: int, seeds: int, run_dir: Path, workers: str = "auto") -> float:
    """``bellmanrl train ALGO --preset zoo --seeds K`` as one process; its wall seconds."""
    cmd = [sys.executable, "-m", "bellmanrl", "train", algo, "--env", env_id, "--preset", "zoo",
           "--timesteps", str(steps), "--run-dir", str(run_dir), "--quiet", "--no-tensorboard",
           "--checkpoint-every", "0", "--workers", workers]
    cmd += ["--seeds", str(seeds)] if seeds > 1 else ["--seed", "0"]
    return _timed(cmd)


def sb3(algo: str, env_id: str, steps: int, seed: int, out: Path) -> float:
    """One SB3 seed as one process (import, train, save); its wall seconds."""
    return _timed([sys.executable, "-c", SB3_SCRIPT, algo, env_id, str(steps), str(seed), str(out),
                   str(ROOT / "benchmarks")])


def eval_ours(run_dir: Path) -> list[float]:
    """Mean deterministic return of each seed of a run (or parent) folder, episodes 10000-10019."""
    from bellmanrl.deep.evaluation import evaluate
    from bellmanrl.deep.seeds import evaluate_seeds, is_parent

    if is_parent(run_dir):
        return [o["mean"] for o in evaluate_seeds(run_dir, EVAL_EPISODES, seed=EVAL_SEED)["per_seed"]]
    return [evaluate(run_dir, EVAL_EPISODES, seed=EVAL_SEED)["mean"]]


def eval_sb3(algo: str, env_id: str, path: Path) -> float:
    import stable_baselines3 as sb

    from bellmanrl.deep.evaluation import run_episodes

    model = (sb.DQN if algo == "dqn" else sb.PPO).load(str(path), device="cpu")
    rets, _ = run_episodes(lambda obs, det=True: model.predict(obs, deterministic=det)[0], env_id,
                           EVAL_EPISODES, EVAL_SEED)
    return float(np.mean(rets))


def _interval(values: list[float]) -> tuple[float, list[float]]:
    from bellmanrl.stats import t_interval

    iv = t_interval(values)
    return round(iv.mean, 1), [round(iv.low, 1), round(iv.high, 1)]


def sb3_seeds(algo: str, env_id: str, steps: int, seeds: list[int], tmp: Path) -> list[float]:
    """Evaluation means of SB3 over ``seeds`` (trained two at a time, untimed: for the evaluation goal)."""
    paths = [tmp / f"sb3-{algo}-{env_id}-{s}.zip" for s in seeds]
    todo = [(s, p) for s, p in zip(seeds, paths) if not p.exists()]
    with ThreadPoolExecutor(max_workers=2) as pool:
        list(pool.map(lambda sp: sb3(algo, env_id, steps, sp[0], sp[1]), todo))
    return [eval_sb3(algo, env_id, p) for p in paths]


def row(case: str, goal: str, ours_s: float, peer: str, peer_s: float, target: float, **more) -> dict:
    """One goal: ours, the peer of this run, the ratio peer/ours, and whether it meets ``target``."""
    ratio = peer_s / ours_s
    out = {"case": case, "goal": goal, "ours_s": round(ours_s, 1), "peer": peer, "peer_s": round(peer_s, 1),
           "ratio": round(ratio, 2), "met": "met" if ratio >= target else "not met", **more,
           "measured": _now(), "load": _load()}
    extra = "  ".join(f"{k} {v}" for k, v in more.items())
    print(f"{case:16s} {goal:44s} ours {ours_s:7.1f} s  {peer} {peer_s:7.1f} s  ratio {ratio:5.2f}x  "
          f"{out['met']}  {extra}", flush=True)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", help=f"comma-separated cases: {', '.join(CASES)}")
    ap.add_argument("--quick", action="store_true", help="tiny budgets (checks that everything runs)")
    ap.add_argument("--sb3-seeds", type=int, default=10,
                    help="SB3 seeds for the DQN CartPole evaluation goal (default 10; the first is the timed peer)")
    ap.add_argument("--sb3-cache", metavar="DIR",
                    help="keep (and reuse) the untimed SB3 models of the evaluation goal in DIR: a seed's model "
                         "is the same file whichever run trains it, so a long evaluation can be prepared ahead")
    ap.add_argument("--json", metavar="PATH", help="write the rows (and keep other cases' rows of that file)")
    args = ap.parse_args(argv)
    cases = args.only.split(",") if args.only else list(CASES)
    bad = [c for c in cases if c not in CASES]
    if bad:
        ap.error(f"unknown case {bad[0]!r}; known: {', '.join(CASES)}")
    q = args.quick
    cart_dqn, cart_ppo, lunar = (2_000, 4_096, 2_000) if q else (50_000, 100_000, 100_000)
    k10, k5 = (2, 2) if q else (10, 5)
    rec = BenchmarkRecord("seeds")
    kept = []
    if args.json and args.only and Path(args.json).exists():
        kept = [r for r in json.loads(Path(args.json).read_text())["rows"]
                if not any(r["case"] == c or r["case"].startswith(c + "-") for c in cases)]

    def save() -> None:
        """Write what is measured so far (a long run interrupted keeps its finished cases)."""
        if args.json:
            mine = rec.rows
            rec.rows = sorted(kept + mine, key=lambda r: next(i for i, c in enumerate(CASES) if r["case"].startswith(c)))
            rec.write(args.json)
            rec.rows = mine

    print(f"bench_seeds: {os.cpu_count()} CPUs, load average {_load()}, {'quick' if q else 'full'} budgets", flush=True)
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        sb3_time: dict[str, float] = {}
        sb3_cpu: dict[str, float] = {}
        if "dqn-cartpole-10" in cases or "single" in cases:
            sb3_time["dqn"] = sb3("dqn", "CartPole-v1", cart_dqn, 0, tmp / "sb3-dqn-CartPole-v1-0.zip")
            sb3_cpu["dqn"] = last_cpu()
        if "ppo-cartpole-10" in cases or "single" in cases:
            sb3_time["ppo"] = sb3("ppo", "CartPole-v1", cart_ppo, 0, tmp / "sb3-ppo-CartPole-v1-0.zip")
            sb3_cpu["ppo"] = last_cpu()
        if "dqn-cartpole-10" in cases:
            s = ours("dqn", "CartPole-v1", cart_dqn, k10, tmp / "dqn10")
            s_cpu = last_cpu()
            ev = eval_ours(tmp / "dqn10")
            eval_dir = Path(args.sb3_cache) if args.sb3_cache else tmp
            eval_dir.mkdir(parents=True, exist_ok=True)
            if not (eval_dir / "sb3-dqn-CartPole-v1-0.zip").exists():
                shutil.copy(tmp / "sb3-dqn-CartPole-v1-0.zip", eval_dir)
            sb = sb3_seeds("dqn", "CartPole-v1", cart_dqn, list(range(min(args.sb3_seeds, k10) if q else args.sb3_seeds)),
                           eval_dir)
            m, ci = _interval(ev)
            ms, cis = _interval(sb)
            rec.add(**row("dqn-cartpole-10", f"DQN CartPole {cart_dqn // 1000}k: {k10} seeds <= 1 SB3 seed", s, "SB3 1 seed",
                          sb3_time["dqn"], 1.0, ours_cpu_s=s_cpu, peer_cpu_s=sb3_cpu["dqn"], ours_eval=m, ours_ci95=ci, sb3_eval=ms, sb3_ci95=cis,
                          sb3_eval_seeds=len(sb), eval_goal="met" if m >= ms else "not met"))
            save()
        if "ppo-cartpole-10" in cases:
            s = ours("ppo", "CartPole-v1", cart_ppo, k10, tmp / "ppo10")
            s_cpu = last_cpu()
            ev = eval_ours(tmp / "ppo10")
            m, ci = _interval(ev)
            sb = eval_sb3("ppo", "CartPole-v1", tmp / "sb3-ppo-CartPole-v1-0.zip")
            rec.add(**row("ppo-cartpole-10", f"PPO CartPole {cart_ppo // 1000}k: {k10} seeds <= 1 SB3 seed", s, "SB3 1 seed",
                          sb3_time["ppo"], 1.0, ours_cpu_s=s_cpu, peer_cpu_s=sb3_cpu["ppo"], ours_eval=m, ours_ci95=ci, ours_min_eval=round(min(ev), 1),
                          sb3_eval=round(sb, 1), sb3_eval_seeds=1,
                          eval_goal="met" if min(ev) >= 475 or m >= sb else "not met"))
            save()
        if "single" in cases:
            for algo, steps in (("dqn", cart_dqn), ("ppo", cart_ppo)):
                s = ours(algo, "CartPole-v1", steps, 1, tmp / f"single-{algo}")
                s_cpu = last_cpu()
                ev = eval_ours(tmp / f"single-{algo}")[0]
                rec.add(**row(f"single-{algo}", f"{algo.upper()} CartPole {steps // 1000}k, 1 seed, whole process >= 3x SB3", s,
                              "SB3 1 seed", sb3_time[algo], 3.0, ours_cpu_s=s_cpu, peer_cpu_s=sb3_cpu[algo],
                              ours_eval=round(ev, 1)))
                save()
        if "scaling" in cases:
            one = ours("dqn", "CartPole-v1", cart_dqn, 2, tmp / "w1", workers="1")
            one_cpu = last_cpu()
            two = ours("dqn", "CartPole-v1", cart_dqn, 2, tmp / "w2", workers="2")
            two_cpu = last_cpu()
            rec.add(**row("scaling", f"DQN CartPole {cart_dqn // 1000}k, 2 seeds: 2 workers vs 1", two, "1 worker", one, 1.0,
                          ours_cpu_s=two_cpu, peer_cpu_s=one_cpu))
            save()
        if "dqn-lunar-5" in cases:
            s = ours("dqn", "LunarLander-v3", lunar, k5, tmp / "lunar5")
            s_cpu = last_cpu()
            ev = eval_ours(tmp / "lunar5")
            p, p_cpu = [], 0.0
            for i in range(2):
                p.append(sb3("dqn", "LunarLander-v3", lunar, i, tmp / f"sb3-dqn-LunarLander-v3-{i}.zip"))
                p_cpu += last_cpu()
            sb = [eval_sb3("dqn", "LunarLander-v3", tmp / f"sb3-dqn-LunarLander-v3-{i}.zip") for i in range(2)]
            m, ci = _interval(ev)
            ms, cis = _interval(sb)
            rec.add(**row("dqn-lunar-5", f"DQN LunarLander {lunar // 1000}k: {k5} seeds <= 2 SB3 seeds", s,
                          "SB3 2 seeds in turn", sum(p), 1.0, ours_cpu_s=s_cpu, peer_cpu_s=round(p_cpu, 1), ours_eval=m, ours_ci95=ci, sb3_eval=ms, sb3_ci95=cis,
                          sb3_eval_seeds=2))
            save()
    print(f"load average at the end {_load()}")
    save()
    if args.json:
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
