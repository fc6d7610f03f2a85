"""Memory bounds, native crashes and run-folder faults, proven in separate processes where it matters.

The subprocess cases run ``python -m bellmanrl`` under an address-space limit
(``resource.setrlimit(RLIMIT_AS)``): a request that tried to allocate its full size would die
there with ``MemoryError`` or be killed; a crafted sparse file that reached a compiled kernel
would end the process with a signal. Each must instead exit 2 with one error line.
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from robustness_harness import run_cli

ROOT = Path(__file__).resolve().parents[1]
#: Address space the subprocess cases may use: enough for NumPy, SciPy and Numba, not for the requests.
AS_LIMIT = 3 * 2**30


def _limited():
    resource.setrlimit(resource.RLIMIT_AS, (AS_LIMIT, AS_LIMIT))


def _cli_limited(args, cwd):
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    env.pop("BELLMANRL_DEBUG", None)
    return subprocess.run([sys.executable, "-m", "bellmanrl", *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=120, preexec_fn=_limited)


def _npz_bad_index(path):
    np.savez(path, n_states=np.array(2), n_actions=np.array(1), indptr=np.array([0, 1, 2]),
             indices=np.array([1, 2**30], dtype=np.int32), data=np.ones(2), reward=np.zeros(2), gamma=np.array(0.9))


SUBPROCESS_CASES = {
    "model-billion-states": (["solve", "m.json"], {"m.json": json.dumps(
        {"gamma": 0.9, "states": 1_000_000_000, "actions": 2, "transitions": [[0, 0, 0, 1.0]]})}),
    "chain-sample-1e10": (["chain", "Weather", "--sample", "10000000000"], {}),
    "horizon-1e10": (["solve", "m.json", "--algo", "finite-horizon", "--horizon", "10000000000"], {"m.json": json.dumps(
        {"gamma": 0.9, "states": 2, "actions": 1, "transitions": [[0, 0, 1, 1.0], [1, 0, 0, 1.0]]})}),
    "samples-1e13": (["solve", "m.json", "--from-samples", "10000000000000"], {"m.json": json.dumps(
        {"gamma": 0.9, "states": 2, "actions": 1, "transitions": [[0, 0, 1, 1.0], [1, 0, 0, 1.0]]})}),
    "npz-index-past-end": (["solve", "m.npz"], {"m.npz": _npz_bad_index}),
    "learn-1e12-episodes": (["learn", "q-learning", "m.json", "--episodes", "1000000000000"], {"m.json": json.dumps(
        {"gamma": 0.9, "states": 2, "actions": 1, "transitions": [[0, 0, 1, 1.0], [1, 0, 0, 1.0]]})}),
}


@pytest.mark.parametrize("name", sorted(SUBPROCESS_CASES))
def test_bounded_memory_and_no_native_crash_in_a_limited_process(name, tmp_path):
    args, files = SUBPROCESS_CASES[name]
    for rel, content in files.items():
        content(tmp_path / rel) if callable(content) else (tmp_path / rel).write_text(content)
    res = _cli_limited(args, tmp_path)
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode == 2, (res.returncode, res.stderr[-2000:])
    assert len(lines) == 1 and lines[0].startswith("bellmanrl: error:"), res.stderr[-2000:]


def test_billion_step_chain_streams_in_a_limited_process(tmp_path):
    res = _cli_limited(["chain", "Weather", "--steps", "1000000000", "--json"], tmp_path)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    np.testing.assert_allclose(out["distribution"], out["stationary"], atol=1e-12)


# ----------------------------------------------------------------------------- run folders
torch = pytest.importorskip("torch")
TRAIN = ["train", "dqn", "--env", "CartPole-v1", "--set", "learning_starts=50", "--set", "buffer_size=500",
         "--no-tensorboard", "--quiet", "--json"]


@pytest.fixture(scope="module")
def run200(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("faults") / "run"
    out = run_cli([*TRAIN, "--timesteps", "200", "--run-dir", str(d)])
    assert out.status == 0, out.stderr
    return d


def test_a_run_killed_before_its_first_checkpoint_restarts_with_overwrite(run200, tmp_path):
    d = tmp_path / "run"
    shutil.copytree(run200, d)
    (d / "checkpoint.pt").unlink()  # as if killed before the first checkpoint
    (d / "notes.txt").write_text("mine")
    out = run_cli([*TRAIN, "--timesteps", "200", "--run-dir", str(d)])
    assert out.status == 2 and "--overwrite" in out.stderr
    out = run_cli(["train", "--resume", str(d)])
    assert out.status == 2 and "--overwrite" in out.stderr
    out = run_cli([*TRAIN, "--timesteps", "120", "--run-dir", str(d), "--overwrite"])
    assert out.status == 0, out.stderr
    assert json.loads(out.stdout)["steps"] == 120 and (d / "checkpoint.pt").is_file()
    assert (d / "notes.txt").read_text() == "mine"  # only the run's own files are replaced


def test_resume_cleans_stale_temporaries_and_records_the_new_total(run200, tmp_path):
    d = tmp_path / "run"
    shutil.copytree(run200, d)
    stale = d / ".checkpoint.pt.tmp-4194303"  # a writer that no longer exists
    stale.write_bytes(b"half a checkpoint")
    live = d / f".checkpoint.pt.tmp-{os.getppid()}"  # a live process's file is left alone
    live.write_bytes(b"in progress")
    out = run_cli(["train", "--resume", str(d), "--timesteps", "260", "--quiet", "--json"])
    assert out.status == 0, out.stderr
    assert not stale.exists() and live.exists()
    import tomllib

    assert tomllib.loads((d / "config.toml").read_text())["config"]["total_timesteps"] == 260
    assert json.loads(out.stdout)["steps"] == 260


def test_rejected_resume_changes_no_file(run200, tmp_path):
    d = tmp_path / "run"
    shutil.copytree(run200, d)
    before = {p.name: p.read_bytes() for p in d.iterdir() if p.is_file()}
    out = run_cli(["train", "--resume", str(d), "--timesteps", "100"])
    assert out.status == 2 and "already at step 200" in out.stderr
    assert {p.name: p.read_bytes() for p in d.iterdir() if p.is_file()} == before


# ----------------------------------------------------------------------------- tuning studies
pytest.importorskip("optuna")


def test_a_killed_trial_is_marked_failed_when_the_study_is_next_opened(tmp_path, monkeypatch):
    import optuna

    from bellmanrl.experiments import tune as tune_mod

    monkeypatch.setattr(tune_mod, "HEARTBEAT_S", 1)
    monkeypatch.setattr(tune_mod, "GRACE_S", 1)
    url = f"sqlite:///{tmp_path / 'study.db'}"
    storage = tune_mod.open_storage(url)
    study = optuna.create_study(study_name="s", storage=storage, direction="maximize")
    trial = study.ask()
    storage.record_heartbeat(trial._trial_id)  # the trial's process beat once, then was SIGKILLed
    time.sleep(2.5)
    from bellmanrl.experiments.objectives import ObjectiveSpec

    spec = ObjectiveSpec(algo="q-learning", env="FrozenLake-v1", seeds=1, episodes=5)
    reopened = tune_mod.open_study(url, "s", spec)
    assert [t.state.name for t in reopened.trials] == ["FAIL"]


@pytest.mark.slow
def test_two_tune_processes_sharing_a_study_count_their_own_trials(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    db = tmp_path / "shared.db"
    cmd = [sys.executable, "-m", "bellmanrl", "tune", "q-learning", "FrozenLake-v1", "--episodes", "30", "--storage",
           str(db), "--study", "shared", "--json", "--quiet"]
    procs = [subprocess.Popen([*cmd, "--trials", str(n), "--run-dir", str(tmp_path / f"r{n}")], env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for n in (3, 4)]
    outs = [p.communicate(timeout=300) for p in procs]
    for p, (out, err) in zip(procs, outs):
        assert p.returncode == 0, err
    results = [json.loads(out) for out, _ in outs]
    assert [r["new_trials"] for r in results] == [3, 4]
    assert max(len(r["trials"]) for r in results) == 7


# ----------------------------------------------------------------------------- comparisons
def test_compare_writes_each_seed_as_it_finishes_and_resumes_from_them(tmp_path):
    from bellmanrl.experiments.compare import PARTIAL_NAME

    d = tmp_path / "cmp"
    args = ["compare", "q-learning", "FrozenLake-v1", "--seeds", "2", "--episodes", "30", "--run-dir", str(d),
            "--json", "--quiet"]
    first = run_cli(args)
    assert first.status == 0, first.stderr
    lines = (d / PARTIAL_NAME).read_text().splitlines()
    assert len(lines) == 2
    values = json.loads(first.stdout)["rows"][0]["values"]
    # as if killed after seed 0 finished (its recorded value marked) and mid-way through writing seed 1
    rec = json.loads(next(ln for ln in lines if json.loads(ln)["seed"] == 0))
    rec["value"] = 123.0
    (d / PARTIAL_NAME).write_text(json.dumps(rec) + "\n" + '{"label": "q-learn')
    again = run_cli(args)
    assert again.status == 0, again.stderr
    row = json.loads(again.stdout)["rows"][0]
    by_seed = dict(zip(row["seed_ids"], row["values"]))
    assert by_seed[0] == 123.0  # taken from the file, not recomputed
    assert by_seed[1] == pytest.approx(dict(zip(json.loads(first.stdout)["rows"][0]["seed_ids"], values))[1])
    kept = [json.loads(ln) for ln in (d / PARTIAL_NAME).read_text().splitlines() if ln.startswith('{"label": "q-learning"')]
    assert sorted(r["seed"] for r in kept) == [0, 1]  # the recomputed seed 1 was not glued to the cut line
    # another objective (more episodes) reuses nothing
    third = run_cli([*args[:6], "40", *args[7:]])
    assert third.status == 0 and 123.0 not in json.loads(third.stdout)["rows"][0]["values"]


@pytest.mark.slow
def test_compare_killed_mid_run_resumes_to_the_uninterrupted_result(tmp_path):
    import signal

    from bellmanrl.experiments.compare import PARTIAL_NAME

    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    base = [sys.executable, "-m", "bellmanrl", "compare", "q-learning,sarsa", "FrozenLake-v1", "--seeds", "3",
            "--episodes", "100000", "--json", "--quiet"]  # about half a second a seed with the compiled kernels
    clean = subprocess.run([*base, "--run-dir", str(tmp_path / "clean")], env=env, capture_output=True, text=True,
                           timeout=300)
    assert clean.returncode == 0, clean.stderr
    d = tmp_path / "killed"
    proc = subprocess.Popen([*base, "--run-dir", str(d)], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:
        if (d / PARTIAL_NAME).is_file() and (d / PARTIAL_NAME).read_text().count("\n") >= 1:
            break
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done_before = len((d / PARTIAL_NAME).read_text().splitlines())
    assert 1 <= done_before < 6, "the kill came too late to test a resume"
    resumed = subprocess.run([*base, "--run-dir", str(d)], env=env, capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    a, b = json.loads(clean.stdout)["rows"], json.loads(resumed.stdout)["rows"]
    assert [(r["algo"], r["seed_ids"], r["values"]) for r in a] == [(r["algo"], r["seed_ids"], r["values"]) for r in b]
