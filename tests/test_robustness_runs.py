"""Bad-input battery, run folders and the commands that read them: train, evaluate, record, plot.

One tiny DQN run is trained once; each case copies it into its own folder and damages one
thing (a checkpoint field, the episode log, a flag). Every case must give exit status 2 and
exactly one ``bellmanrl: error:`` line, and a rejected resume must leave the run's files as they
were (validate everything before touching any file).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from robustness_harness import run_cli, tree_state

torch = pytest.importorskip("torch")


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    """A finished 300-step DQN run on CartPole (its checkpoint, config and logs)."""
    d = tmp_path_factory.mktemp("trained") / "run"
    out = run_cli(["train", "dqn", "--env", "CartPole-v1", "--timesteps", "300", "--set", "learning_starts=100",
                   "--set", "buffer_size=1000", "--run-dir", str(d), "--no-tensorboard", "--no-progress", "--json"])
    assert out.status == 0, out.stderr
    return d


def _edit_state(change):
    """A damager of ``run/checkpoint.pt``: loads it (weights only), applies ``change(state)``, saves it."""

    def damage(run: Path) -> None:
        state = torch.load(run / "checkpoint.pt", weights_only=True)
        change(state)
        torch.save(state, run / "checkpoint.pt")

    return damage


def _set(key, value):
    return _edit_state(lambda s: s.__setitem__(key, value))


def _drop(key):
    return _edit_state(lambda s: s.pop(key))


def _bad_shape(state):
    name = next(iter(state["model"]))
    state["model"][name] = torch.zeros(7, 3, 2)


class Foreign:
    """A class no weights-only loader may build."""


def _raw(data: bytes):
    return lambda run: (run / "checkpoint.pt").write_bytes(data)


CHECKPOINT_DAMAGE = {
    "version-text": _set("format_version", "one"),
    "version-list": _set("format_version", [1]),
    "version-newer": _set("format_version", 999),
    "no-model": _drop("model"),
    "no-config": _drop("config"),
    "no-step": _drop("step"),
    "no-algo": _drop("algo"),
    "model-shape": _edit_state(_bad_shape),
    "model-not-table": _set("model", "weights"),
    "config-not-table": _set("config", "lr=1"),
    "config-bad-field": _edit_state(lambda s: s["config"].__setitem__("learning_rate", "fast")),
    "config-unknown-field": _edit_state(lambda s: s["config"].__setitem__("warp_drive", 9)),
    "step-text": _set("step", "many"),
    "step-negative": _set("step", -5),
    "algo-unknown": _set("algo", "no-such-algo"),
    "algo-number": _set("algo", 7),
    "format-other": _set("format", "someone-else"),
    "log-counts-text": _set("log_counts", {"episodes": "lots"}),
    "log-counts-too-many": _set("log_counts", {"episodes": 10**6, "scalars": 0}),
    "pickle-in-zip": lambda run: torch.save({"format": "bellmanrl-checkpoint", "x": Foreign()}, run / "checkpoint.pt"),
    "random-bytes": _raw(bytes(range(256)) * 4),
    "empty": _raw(b""),
    "truncated": lambda run: (run / "checkpoint.pt").write_bytes((run / "checkpoint.pt").read_bytes()[:300]),
    "text": _raw(b"hello, I am not a checkpoint\n"),
    "folder": lambda run: ((run / "checkpoint.pt").unlink(), (run / "checkpoint.pt").mkdir()),
}
READERS = {
    "evaluate": ("evaluate", "{d}/run", "--episodes", "1"),
    "record": ("record", "{d}/run", "--out", "{d}/e.gif", "--max-steps", "5"),
    "resume": ("train", "--resume", "{d}/run", "--timesteps", "400", "--no-tensorboard", "--no-progress"),
}
CASES = [(f"{reader}-checkpoint-{name}", argv, damage)
         for name, damage in CHECKPOINT_DAMAGE.items() for reader, argv in READERS.items()
         if reader == "resume" or not name.startswith("log-counts")]  # only a resume reads the logs

EPISODE_DAMAGE = {
    "binary": b"\xff\xfe\x00\x01\x80",
    "no-header": b"1,2,3,4\n",
    "text-step": None,
    "text-return": None,
    "empty": b"",
    "huge-step": b"step,episode,return,length,seconds\n" + b"9" * 40 + b",0,1.0,5,0.1\n",
    "infinite-return": b"step,episode,return,length,seconds\n10,0,inf,5,0.1\n",
}


def _episodes(data):
    def damage(run: Path) -> None:
        path = run / "episodes.csv"
        if data is not None:
            path.write_bytes(data)
            return
        lines = path.read_text().splitlines()
        cols = lines[1].split(",")
        cols[0 if damage.which == "step" else 2] = "seven"
        path.write_text("\n".join([lines[0], ",".join(cols), *lines[2:]]) + "\n")

    return damage


for _name, _data in EPISODE_DAMAGE.items():
    _d = _episodes(_data)
    _d.which = "step" if _name == "text-step" else "return"
    CASES.append((f"plot-episodes-{_name}", ("plot", "{d}/run", "--out", "{d}/c.png"), _d))

_keep = lambda run: None  # noqa: E731
_no_checkpoint = lambda run: (run / "checkpoint.pt").unlink()  # noqa: E731
CASES += [
    ("plot-out-suffix", ("plot", "{d}/run", "--out", "{d}/c.xyz"), _keep),
    ("plot-out-folder", ("plot", "{d}/run", "--out", "{d}"), _keep),
    ("plot-out-unwritable", ("plot", "{d}/run", "--out", "/proc/nowhere/c.png"), _keep),
    ("plot-missing-run", ("plot", "{d}/nope"), _keep),
    ("plot-window-zero", ("plot", "{d}/run", "--window", "0"), _keep),
    ("record-fps-zero", ("record", "{d}/run", "--out", "{d}/e.gif", "--fps", "0"), _keep),
    ("record-fps-negative", ("record", "{d}/run", "--out", "{d}/e.gif", "--fps", "-1"), _keep),
    ("record-max-steps-negative", ("record", "{d}/run", "--out", "{d}/e.gif", "--max-steps", "-1"), _keep),
    ("record-max-steps-zero", ("record", "{d}/run", "--out", "{d}/e.gif", "--max-steps", "0"), _keep),
    ("record-out-folder", ("record", "{d}/run", "--out", "{d}"), _keep),
    ("record-out-suffix", ("record", "{d}/run", "--out", "{d}/e.png"), _keep),
    ("record-out-unwritable", ("record", "{d}/run", "--out", "/proc/nowhere/e.gif"), _keep),
    ("record-out-under-file", ("record", "{d}/run", "--out", "{d}/run/config.toml/e.gif"), _keep),
    ("record-seed-negative", ("record", "{d}/run", "--out", "{d}/e.gif", "--seed", "-1"), _keep),
    ("record-seed-huge", ("record", "{d}/run", "--out", "{d}/e.gif", "--seed", str(2**70)), _keep),
    ("evaluate-episodes-zero", ("evaluate", "{d}/run", "--episodes", "0"), _keep),
    ("evaluate-episodes-negative", ("evaluate", "{d}/run", "--episodes", "-3"), _keep),
    ("evaluate-seed-negative", ("evaluate", "{d}/run", "--seed", "-1"), _keep),
    ("evaluate-not-a-run", ("evaluate", "{d}"), _keep),
    ("evaluate-no-checkpoint", ("evaluate", "{d}/run"), _no_checkpoint),
    ("resume-timesteps-below-step", ("train", "--resume", "{d}/run", "--timesteps", "100"), _keep),
    ("resume-timesteps-negative", ("train", "--resume", "{d}/run", "--timesteps", "-1"), _keep),
    ("resume-with-seed", ("train", "--resume", "{d}/run", "--seed", "3"), _keep),
    ("resume-before-first-checkpoint", ("train", "--resume", "{d}/run", "--timesteps", "400"), _no_checkpoint),
    ("resume-missing", ("train", "--resume", "{d}/nope"), _keep),
    ("resume-a-file", ("train", "--resume", "{d}/run/config.toml"), _keep),
    ("train-into-started-run", ("train", "dqn", "--env", "CartPole-v1", "--run-dir", "{d}/run", "--timesteps", "200"), _keep),
    ("train-into-run-without-checkpoint", ("train", "dqn", "--env", "CartPole-v1", "--run-dir", "{d}/run",
                                           "--timesteps", "200"), _no_checkpoint),
    ("train-run-dir-is-file", ("train", "dqn", "--env", "CartPole-v1", "--run-dir", "{d}/run/config.toml",
                               "--timesteps", "200"), _keep),
    ("train-run-dir-under-file", ("train", "dqn", "--env", "CartPole-v1", "--run-dir", "{d}/run/config.toml/x",
                                  "--timesteps", "200"), _keep),
]


@pytest.mark.parametrize("name,argv,damage", CASES, ids=[c[0] for c in CASES])
def test_damaged_run_is_one_line_and_untouched(name, argv, damage, trained, tmp_path):
    case_dir = tmp_path / "case"
    run = case_dir / "run"
    shutil.copytree(trained, run)
    damage(run)
    before = tree_state(run)
    folder_parent = tmp_path
    # check_case writes into tmp_path/case itself: hand it the prepared folder by name
    outcome = _run_in(case_dir, argv)
    assert tree_state(run) == before, f"{name}: the run folder changed"
    del folder_parent, outcome


def _run_in(folder: Path, argv) -> object:
    import os

    from robustness_harness import problems

    cwd = os.getcwd()
    os.chdir(folder)
    try:
        outcome = run_cli([a.replace("{d}", str(folder)) for a in argv])
    finally:
        os.chdir(cwd)
    found = problems(outcome)
    assert not found, f"{argv}: {'; '.join(found)}\n" + "\n".join(outcome.stderr.splitlines()[-4:])
    return outcome
