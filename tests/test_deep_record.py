"""`record`: one episode of a trained run rendered to GIF and to MP4, read back frame for frame."""

from __future__ import annotations

import subprocess
import sys

import imageio.v2 as imageio
import numpy as np
import pytest

from bellmanrl.deep import dqn
from bellmanrl.deep.evaluation import record
from bellmanrl.deep.run import Run
from bellmanrl.errors import ConfigError


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("rec") / "run"
    cfg = dqn.Config(env_id="CartPole-v1", total_timesteps=600, learning_starts=200, train_freq=4, hidden=(16,),
                     log_interval=5000)
    dqn.train(cfg, Run(d, algo="dqn", config=cfg, tensorboard=False))
    return d


@pytest.mark.parametrize("suffix", [".gif", ".mp4"])
def test_record_writes_every_frame_of_the_episode(run_dir, tmp_path, suffix):
    out = tmp_path / f"episode{suffix}"
    info = record(run_dir, out, max_steps=25, fps=20)
    assert info["length"] <= 25 and info["frames"] == info["length"] + 1
    frames = imageio.mimread(out, memtest=False)
    if suffix == ".mp4":
        assert len(frames) == info["frames"]
    else:  # the GIF writer merges identical consecutive frames (their durations add up)
        assert info["frames"] - 3 <= len(frames) <= info["frames"]
    assert frames[0].shape[:2] == (400, 600)  # CartPole's rgb_array size
    assert np.asarray(frames[0]).std() > 0  # a picture, not a blank frame


def test_record_rejects_other_formats_in_one_line(run_dir, tmp_path):
    with pytest.raises(ConfigError, match=r"must end in \.gif or \.mp4"):
        record(run_dir, tmp_path / "episode.avi")
    p = subprocess.run([sys.executable, "-m", "bellmanrl", "record", str(run_dir), "--out", str(tmp_path / "e.webm")],
                       capture_output=True, text=True)
    assert p.returncode != 0 and "Traceback" not in p.stderr and ".gif or .mp4" in p.stderr
