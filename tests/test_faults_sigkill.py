"""SIGKILL at seeded random moments: `train` (value-based and policy-gradient), `learn --seeds`, saved agents.

A SIGKILL gives a process no chance to clean up, so what is on disk when it lands is what the
next command finds. Each test kills a real ``python -m bellmanrl`` process at moments drawn
from a seeded generator, then checks what a user would: the run resumes to exact step counts
with logs that have neither gaps nor duplicates, every file that loads is whole, and a saved
agent (the user's earlier work) is never lost or half-replaced.
"""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "src"), os.environ.get("PYTHONPATH", "")])}


def _bellmanrl(*args: str) -> list[str]:
    return [sys.executable, "-m", "bellmanrl", *args]


def _kill_after(proc: subprocess.Popen, ready, delay: float, timeout: float = 120) -> bool:
    """SIGKILL ``proc`` ``delay`` seconds after ``ready()`` first holds; False if it finished first."""
    deadline = time.monotonic() + timeout
    while not ready():
        if proc.poll() is not None:
            return False
        assert time.monotonic() < deadline, "the process never reached the point to kill it at"
        time.sleep(0.02)
    end = time.monotonic() + delay
    while time.monotonic() < end:
        if proc.poll() is not None:
            return False
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    return True


def _last_step(run: Path) -> int:
    """The step of the last episode a running ``train`` has logged (0 before the first)."""
    try:
        lines = (run / "episodes.csv").read_text().splitlines()
    except OSError:
        return 0
    try:
        return int(lines[-1].split(",")[0]) if len(lines) > 1 else 0
    except ValueError:  # a row being written
        return 0


# --------------------------------------------------------------------------- train, every family

# A value-based learner (replay buffer, target network: DQN; C51, QR-DQN and Rainbow share its
# step and checkpoint code) and a policy-gradient one (vectorized rollouts: PPO; REINFORCE,
# actor-critic and A2C share its checkpoint code). Small networks keep each run a few seconds.
FAMILIES = {
    "dqn": (["--timesteps", "3000", "--checkpoint-every", "500", "--set", "learning_starts=500",
             "--set", "hidden=[32]", "--set", "log_interval=250"], 250),
    "ppo": (["--timesteps", "8192", "--checkpoint-every", "1024", "--set", "n_epochs=4", "--set", "hidden=[32]"], 256),
}


@pytest.mark.slow
@pytest.mark.parametrize("algo", sorted(FAMILIES))
def test_train_sigkilled_at_a_random_moment_resumes_to_exact_counts(algo, tmp_path):
    extra, log_every = FAMILIES[algo]
    total = int(extra[1])
    run = tmp_path / "run"
    rng = np.random.default_rng(sorted(FAMILIES).index(algo))
    cmd = _bellmanrl("train", algo, "--env", "CartPole-v1", "--seed", "3", "--run-dir", str(run),
                     "--no-tensorboard", "--quiet", *extra)
    every = int(extra[3])
    # Killed at a random step between its first checkpoint and its last: its logs then run past
    # the checkpoint it will resume from.
    target = int(rng.integers(every + 1, total - every))
    proc = subprocess.Popen(cmd, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    killed = _kill_after(proc, lambda: _last_step(run) >= target, delay=0.0)
    assert killed, f"the run finished before the kill: {proc.stderr.read().decode()[-500:]}"
    from bellmanrl.deep.run import load_checkpoint

    at_kill = load_checkpoint(run)["step"]
    assert every <= at_kill < total  # the kill landed mid-run
    resumed = subprocess.run(_bellmanrl("train", "--resume", str(run), "--no-tensorboard", "--quiet", "--json"),
                             env=ENV, capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    out = json.loads(resumed.stdout)
    assert out["steps"] == total and out["stop_reason"] == "done"

    with open(run / "episodes.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    episodes = [int(r["episode"]) for r in rows]
    steps = [int(r["step"]) for r in rows]
    assert episodes == list(range(1, len(rows) + 1))  # no episode lost or repeated across the kill
    # never back in time (episodes of several vectorized environments may end at one step)
    assert all(b >= a for a, b in zip(steps, steps[1:])) and steps[-1] <= total
    logged = [json.loads(line)["step"] for line in (run / "scalars.jsonl").read_text().splitlines()]
    assert logged == list(range(log_every, total + 1, log_every))  # the uninterrupted run's rows, once each
    assert not list(run.glob(".*.tmp-*"))  # the killed writer's temporaries are gone
    assert (run / "resumes.txt").read_text().split() == [str(at_kill)]  # resumed from the last checkpoint
    assert load_checkpoint(run)["step"] == total


# --------------------------------------------------------------------------- saved tabular agents


class _Killed(BaseException):
    """Raised where a kill would have stopped the save."""


def _agent(episodes: int):
    from bellmanrl.agents.tabular import QLearning

    return QLearning("FrozenLake-v1", seed=episodes).learn(episodes)


@pytest.mark.parametrize("die_at", [1, 2])
def test_a_save_killed_part_way_leaves_the_earlier_agent_or_the_new_one(die_at, tmp_path, monkeypatch):
    """Killed after writing the new table (1) or after switching ``agent.toml`` (2)."""
    import bellmanrl.agents.tabular as tabular
    from bellmanrl.agents.tabular import QLearning

    folder = tmp_path / "agent"
    old, new = _agent(50), _agent(80)
    old.save(folder)
    writes = []
    real = tabular.atomic_write_bytes

    def write_then_die(path, data):
        real(path, data)
        writes.append(path)
        if len(writes) == die_at:
            raise _Killed

    monkeypatch.setattr(tabular, "atomic_write_bytes", write_then_die)
    with pytest.raises(_Killed):
        new.save(folder)
    monkeypatch.undo()
    back = QLearning.load(folder)
    expected = old if die_at == 1 else new
    assert back.episodes_done == expected.episodes_done
    np.testing.assert_array_equal(back.Q, expected.Q)
    # The next save clears what the killed one left and leaves exactly one table.
    new.save(folder)
    assert len(list(folder.glob("q_table*.npz"))) == 1
    np.testing.assert_array_equal(QLearning.load(folder).Q, new.Q)


def test_a_damaged_table_and_a_stale_temporary_are_handled(tmp_path):
    from bellmanrl.agents.tabular import QLearning
    from bellmanrl.errors import CheckpointError

    folder = tmp_path / "agent"
    agent = _agent(30)
    agent.save(folder)
    (folder / ".agent.toml.tmp-999999999").write_bytes(b"half a file")  # a killed writer's leftover
    assert QLearning.load(folder).episodes_done == 30  # the temporary is never read
    (table,) = folder.glob("q_table-*.npz")
    data = bytearray(table.read_bytes())
    data[-30] ^= 0xFF
    table.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="SHA-256"):
        QLearning.load(folder)
    agent.save(folder)
    assert not list(folder.glob(".*.tmp-*")) and QLearning.load(folder).episodes_done == 30


def test_a_folder_saved_before_hashed_tables_still_loads(tmp_path):
    import tomllib

    import tomli_w

    from bellmanrl.agents.tabular import QLearning

    folder = tmp_path / "agent"
    agent = _agent(30)
    agent.save(folder)
    (table,) = folder.glob("q_table-*.npz")
    table.rename(folder / "q_table.npz")
    data = tomllib.loads((folder / "agent.toml").read_text())
    del data["table"], data["table_sha256"]
    (folder / "agent.toml").write_text(tomli_w.dumps(data))
    np.testing.assert_array_equal(QLearning.load(folder).Q, agent.Q)
    agent.save(folder)  # saving over it replaces the old-style table too
    assert [p.name for p in folder.glob("q_table*.npz")] != ["q_table.npz"]
    assert len(list(folder.glob("q_table*.npz"))) == 1


@pytest.mark.slow
def test_learn_seeds_sigkilled_at_random_moments_never_loses_the_saved_agent(tmp_path):
    from bellmanrl.agents.tabular import QLearning

    saved, figure = tmp_path / "agent", tmp_path / "figures" / "learn.png"
    _agent(200).save(saved)  # the user's earlier work
    earlier = QLearning.load(saved)
    cmd = _bellmanrl("learn", "q-learning", "FrozenLake-v1", "--seeds", "4", "--episodes", "20000", "--seed", "2",
                     "--save", str(saved), "--plot", str(figure), "--quiet")
    rng = np.random.default_rng(12)
    t0 = time.monotonic()
    clean = subprocess.run(cmd, env=ENV, capture_output=True, timeout=300)
    duration = time.monotonic() - t0
    assert clean.returncode == 0, clean.stderr
    finished = QLearning.load(saved)
    assert finished.episodes_done == 20000 and figure.stat().st_size > 0
    earlier.save(saved)  # back to the user's earlier agent, then kill the same command repeatedly
    states = set()
    for delay in rng.uniform(0.3, 1.0, size=3) * duration:
        proc = subprocess.Popen(cmd, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        _kill_after(proc, lambda: True, delay=float(delay))
        back = QLearning.load(saved)  # whole, and either the earlier agent or the new one
        if back.episodes_done == earlier.episodes_done:
            np.testing.assert_array_equal(back.Q, earlier.Q)
            states.add("earlier")
        else:
            np.testing.assert_array_equal(back.Q, finished.Q)  # the same seeds: the same table
            states.add("new")
        assert len(list(saved.glob("q_table*.npz"))) <= 2
        if figure.exists():
            from PIL import Image

            with Image.open(figure) as im:
                im.verify()  # a figure on disk is a whole image
    rerun = subprocess.run(cmd, env=ENV, capture_output=True, timeout=300)  # and the command still just works
    assert rerun.returncode == 0, rerun.stderr
    np.testing.assert_array_equal(QLearning.load(saved).Q, finished.Q)
    assert len(list(saved.glob("q_table*.npz"))) == 1 and not list(saved.glob(".*.tmp-*"))
    assert states  # at least one kill landed (recorded which the folder held, for a failing run's report)


# --------------------------------------------------------------------------- every algorithm, in-process

SMALL_CONFIGS = {
    "dqn": dict(learning_starts=200, log_interval=200, buffer_size=5000),
    "c51": dict(learning_starts=200, log_interval=200, buffer_size=5000),
    "qrdqn": dict(learning_starts=200, log_interval=200, buffer_size=5000, n_quantiles=20),
    "rainbow": dict(learning_starts=200, log_interval=200, buffer_size=5000),
    "reinforce": dict(n_envs=4),
    "actor-critic": dict(n_envs=4, log_interval=50),
    "a2c": dict(n_envs=4),
    "ppo": dict(n_envs=4, n_steps=32, batch_size=64, n_epochs=2),
}


@pytest.mark.slow
@pytest.mark.parametrize("algo", list(SMALL_CONFIGS))
def test_every_algorithm_stopped_past_a_checkpoint_resumes_to_exact_counts(algo, tmp_path):
    """The cheap complement of the SIGKILL tests above, for each of the eight algorithms: the run
    stops where a kill would (logs past the last checkpoint, nothing after), then resumes."""
    import importlib

    from bellmanrl.deep.registry import ALGORITHMS
    from bellmanrl.deep.run import Run, load_checkpoint
    from killed_run import train_until_killed

    module = importlib.import_module(ALGORITHMS[algo])
    total = 2560  # a whole number of rollouts of every on-policy learner here (4 x 32, 4 x 5)
    cfg = module.Config(env_id="CartPole-v1", total_timesteps=total, seed=5, hidden=(16,), **SMALL_CONFIGS[algo])
    kw = dict(algo=algo, config=cfg, checkpoint_every=800, tensorboard=False)
    train_until_killed(module, cfg, Run(tmp_path / "run", **kw), after_step=1300)
    at_kill = load_checkpoint(tmp_path / "run")["step"]
    assert 800 <= at_kill <= 1300
    run, state, mod, config = Run.resume(tmp_path / "run", checkpoint_every=800, tensorboard=False)
    assert state["step"] == at_kill and config == cfg
    resumed = mod.train(config, run, resume_state=state)
    if algo == "reinforce":  # it finishes each batch of episodes, so it ends past the budget: where an uninterrupted run ends
        total = module.train(cfg, Run(tmp_path / "full", **kw)).steps
    assert resumed.steps == total and load_checkpoint(tmp_path / "run")["step"] == total
    with open(tmp_path / "run" / "episodes.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["episode"]) for r in rows] == list(range(1, len(rows) + 1))
    steps = [int(r["step"]) for r in rows]
    assert all(b >= a for a, b in zip(steps, steps[1:])) and steps[-1] <= total
    logged = [json.loads(line)["step"] for line in (tmp_path / "run" / "scalars.jsonl").read_text().splitlines()]
    assert all(b > a for a, b in zip(logged, logged[1:])), "a statistics row was logged twice"
