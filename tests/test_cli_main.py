"""The command dispatcher: user errors are one line and a non-zero exit, never a traceback."""

import subprocess
import sys

import pytest

from bellmanrl.cli.main import main
from bellmanrl.cli.common import parse_kwargs, to_jsonable
from bellmanrl.errors import ConfigError

import numpy as np


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "bellmanrl.cli.main", *args], capture_output=True, text=True, timeout=120)


def test_unknown_command_is_one_line():
    proc = run_cli("no-such-command")
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip().startswith("bellmanrl: error:")
    assert len(proc.stderr.strip().splitlines()) == 1


def test_help_lists_commands():
    proc = run_cli("--help")
    assert proc.returncode == 0
    assert "tour" in proc.stdout


def test_no_command_prints_help(capsys):
    assert main([]) == 2


def test_parse_kwargs():
    assert parse_kwargs(["map_name=8x8", "is_slippery=false", "size=5", "p=0.8"]) == {
        "map_name": "8x8", "is_slippery": False, "size": 5, "p": 0.8,
    }
    with pytest.raises(ConfigError, match="key=value"):
        parse_kwargs(["oops"])


def test_to_jsonable_converts_numpy():
    out = to_jsonable({"a": np.arange(3), "b": np.float32(1.5), 3: [np.int64(2)]})
    assert out == {"a": [0, 1, 2], "b": 1.5, "3": [2]}
