"""The documentation runs: the site builds strictly and every snippet in it executes.

Snippet convention (README.md and every page under docs/):

- a ```console block: each line starting with ``$ `` is a shell command (a line ending in
  ``\\`` continues on the next); ``bellmanrl`` means ``python -m bellmanrl`` of this checkout.
  It must exit 0, except when the output shown under it starts with ``bellmanrl: error:``: then
  it must fail with exit status 2 and print such a line (documented errors stay true). Other
  lines are output shown to readers and are not compared.
- a ```python block: executed; the blocks of one page run in order in one interpreter.
- anything that must not run: ```text (or a data language: toml, json, csv).

Commands and Python blocks of a page run in one fresh temporary folder holding a copy of
``examples/``, so paths read as they do from the repository root and nothing is written into
the checkout. Cases are parametrized per block and named ``page:line``.
"""

from __future__ import annotations

import json
import os
import re
import select
import shutil
import subprocess
import sys
import textwrap
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", ROOT / "CONTRIBUTING.md", *sorted((ROOT / "docs").rglob("*.md"))]
README_MAX_LINES = 300
RUN_LANGS = {"console", "python"}
# Languages that look runnable but would silently not run: write console, python or text.
AMBIGUOUS_LANGS = {"", "sh", "shell", "bash", "zsh", "py", "python3", "pycon"}
BLOCK_TIMEOUT_S = 300

_FENCE = re.compile(r"^(?P<indent>\s*)(?P<fence>`{3,}|~{3,})(?P<lang>[\w+-]*)\s*$")


@dataclass(frozen=True)
class Block:
    page: Path
    line: int  # 1-based line of the opening fence
    lang: str
    text: str

    @property
    def name(self) -> str:
        page = self.page.relative_to(ROOT) if self.page.is_relative_to(ROOT) else self.page.name
        return f"{page}:{self.line}"


def fenced_blocks(page: Path) -> list[Block]:
    """Every fenced code block of a markdown page, with its language and opening line."""
    blocks, lines = [], page.read_text(encoding="utf-8").splitlines()
    i = 0
    while i < len(lines):
        m = _FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        indent, fence, start = len(m["indent"]), m["fence"], i
        body = []
        i += 1
        while i < len(lines) and not (lines[i].strip().startswith(fence) and lines[i].strip().strip(fence[0]) == ""):
            body.append(lines[i][indent:] if lines[i][:indent].strip() == "" else lines[i])
            i += 1
        blocks.append(Block(page, start + 1, m["lang"].lower(), "\n".join(body)))
        i += 1
    return blocks


def console_commands(text: str) -> list[tuple[str, list[str]]]:
    """The ``$ `` commands of a console block, each with the output lines shown under it."""
    commands: list[tuple[str, list[str]]] = []
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        line = lines[i]
        if line.startswith("$ "):
            cmd = line[2:]
            while cmd.endswith("\\") and i + 1 < len(lines):
                i += 1
                cmd = cmd[:-1] + " " + lines[i].strip()
            commands.append((cmd, []))
        elif commands:
            commands[-1][1].append(line)
        i += 1
    return commands


ALL_BLOCKS = [b for page in PAGES for b in fenced_blocks(page)]
RUN_BLOCKS = [b for b in ALL_BLOCKS if b.lang in RUN_LANGS]


# --- where snippets run ---------------------------------------------------------------------

def _env(bin_dir: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "src"), *filter(None, [env.get("PYTHONPATH")])])
    env["PATH"] = os.pathsep.join([str(bin_dir), env.get("PATH", "")])
    env["MPLBACKEND"] = "Agg"
    env.pop("BELLMANRL_DEBUG", None)
    return env


@pytest.fixture(scope="module")
def sandbox(tmp_path_factory):
    """One working folder (with a copy of examples/) per page, a ``bellmanrl`` on PATH, Python workers."""
    bin_dir = tmp_path_factory.mktemp("bin")
    launcher = bin_dir / "bellmanrl"
    launcher.write_text(f'#!/bin/sh\nexec "{sys.executable}" -m bellmanrl "$@"\n')
    launcher.chmod(0o755)
    box = _Sandbox(tmp_path_factory, _env(bin_dir))
    yield box
    box.close()


class _Sandbox:
    def __init__(self, factory, env: dict[str, str]):
        self.factory, self.env = factory, env
        self.dirs: dict[Path, Path] = {}
        self.workers: dict[Path, subprocess.Popen] = {}

    def folder(self, page: Path) -> Path:
        if page not in self.dirs:
            d = self.factory.mktemp(re.sub(r"\W", "_", str(page.relative_to(ROOT))))
            shutil.copytree(ROOT / "examples", d / "examples", ignore=shutil.ignore_patterns("__pycache__"))
            self.dirs[page] = d
        return self.dirs[page]

    def worker(self, page: Path) -> subprocess.Popen:
        if page not in self.workers:
            log = open(self.folder(page) / ".worker-stderr.txt", "w")
            self.workers[page] = subprocess.Popen(
                [sys.executable, "-u", "-c", _WORKER], cwd=self.folder(page), env=self.env,
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=log, text=True,
            )
        return self.workers[page]

    def close(self) -> None:
        for proc in self.workers.values():
            proc.stdin.close()
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()


# A page's Python blocks run in one namespace in a separate interpreter, so that what they
# import or switch on (threads, float modes, Matplotlib state) stays out of the test process.
_WORKER = textwrap.dedent('''
    import contextlib, io, json, os, sys, traceback
    replies = os.fdopen(os.dup(1), "w")  # the protocol; whatever writes to fd 1 itself goes to the log
    os.dup2(2, 1)
    namespace = {"__name__": "__main__"}
    for line in sys.stdin:
        request = json.loads(line)
        out = io.StringIO()
        try:
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
                exec(compile(request["code"], request["name"], "exec"), namespace)
            reply = {"ok": True, "output": out.getvalue()}
        except BaseException:
            reply = {"ok": False, "output": out.getvalue(), "error": traceback.format_exc()}
        replies.write(json.dumps(reply) + "\\n")
        replies.flush()
''')


def _run_python(box: _Sandbox, block: Block) -> None:
    proc = box.worker(block.page)
    code = "\n" * (block.line) + block.text  # line numbers in tracebacks are the page's
    proc.stdin.write(json.dumps({"code": code, "name": str(block.page.relative_to(ROOT))}) + "\n")
    proc.stdin.flush()
    ready, _, _ = select.select([proc.stdout], [], [], BLOCK_TIMEOUT_S)
    if not ready:
        proc.kill()
        pytest.fail(f"{block.name}: python block ran past {BLOCK_TIMEOUT_S} s")
    reply = proc.stdout.readline()
    if not reply:
        err = (box.folder(block.page) / ".worker-stderr.txt").read_text()[-3000:]
        pytest.fail(f"{block.name}: the Python worker died\n{err}")
    reply = json.loads(reply)
    if not reply["ok"]:
        pytest.fail(f"{block.name}: python block failed\n{reply['output'][-2000:]}\n{reply['error']}")


def _run_console(box: _Sandbox, block: Block) -> None:
    commands = console_commands(block.text)
    assert commands, f"{block.name}: a console block without a `$ ` command (use ```text for output alone)"
    for cmd, shown in commands:
        proc = subprocess.run(cmd, shell=True, executable="/bin/bash", cwd=box.folder(block.page),
                              env=box.env, capture_output=True, text=True, timeout=BLOCK_TIMEOUT_S,
                              stdin=subprocess.DEVNULL)
        shows_error = bool(shown) and shown[0].startswith("bellmanrl: error:")
        where = f"{block.name}: `$ {cmd}` exited {proc.returncode}"
        if shows_error:
            assert proc.returncode == 2 and proc.stderr.startswith("bellmanrl: error:"), (
                f"{where}, expected the one-line error shown (exit 2)\n{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}")
        else:
            assert proc.returncode == 0, f"{where}\n{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}"


# --- the tests ------------------------------------------------------------------------------

@pytest.mark.parametrize("block", RUN_BLOCKS, ids=[b.name for b in RUN_BLOCKS])
def test_snippet_runs(block: Block, sandbox) -> None:
    if block.lang == "python":
        _run_python(sandbox, block)
    else:
        _run_console(sandbox, block)


def test_every_block_says_whether_it_runs() -> None:
    unclear = [f"{b.name} (```{b.lang})" for b in ALL_BLOCKS if b.lang in AMBIGUOUS_LANGS]
    assert not unclear, "use ```console, ```python or ```text: " + ", ".join(unclear)


def test_snippets_exist() -> None:
    # The harness must find the snippets it claims to run (a broken fence parser finds none).
    pages_with_code = {b.page for b in RUN_BLOCKS}
    assert ROOT / "README.md" in pages_with_code
    assert len(RUN_BLOCKS) >= 30


def test_fence_parser(tmp_path) -> None:
    page = tmp_path / "page.md"
    page.write_text("x\n```console\n$ bellmanrl envs \\\n  --json\nout\n```\n  ```python\n  a = 1\n  ```\n")
    blocks = fenced_blocks(page)
    assert [(b.lang, b.line) for b in blocks] == [("console", 2), ("python", 7)]
    assert console_commands(blocks[0].text) == [("bellmanrl envs  --json", ["out"])]
    assert blocks[1].text == "a = 1"


def test_readme_is_a_front_page() -> None:
    n = len((ROOT / "README.md").read_text(encoding="utf-8").splitlines())
    assert n <= README_MAX_LINES, f"README.md has {n} lines; the details belong in docs/"


@pytest.mark.slow
def test_site_builds_strictly(tmp_path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--config-file", str(ROOT / "mkdocs.yml"),
         "--site-dir", str(tmp_path / "site")],
        cwd=ROOT, capture_output=True, text=True, timeout=600,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-5000:]
    assert (tmp_path / "site" / "reference" / "cli" / "index.html").exists()
    cli = (tmp_path / "site" / "reference" / "cli" / "index.html").read_text()
    assert "--timesteps" in cli and "--episodes-file" in cli  # generated from the parsers


def test_benchmark_records_are_shown_with_date_and_machine() -> None:
    # Every recorded run under docs/benchmarks/data/ says when and where it ran, and a page shows it.
    pages = "\n".join(p.read_text(encoding="utf-8") for p in (ROOT / "docs" / "benchmarks").glob("*.md"))
    records = sorted((ROOT / "docs" / "benchmarks" / "data").glob("*.json"))
    assert records
    for path in records:
        record = json.loads(path.read_text())
        meta = record["meta"]
        assert re.fullmatch(r"\d{4}-\d\d-\d\d \d\d:\d\d", meta["started"]), path.name
        assert meta["machine"]["cpus"] and meta["machine"]["cpu"], path.name
        assert record["rows"] and all(isinstance(r, dict) for r in record["rows"]), path.name
        assert f"<!-- benchmark-table: {path.name} -->" in pages, f"{path.name} is on no benchmark page"


def test_harness_fails_what_does_not_run(sandbox) -> None:
    # The checks above mean something only if a broken snippet fails them.
    page = ROOT / "docs" / "harness-check.md"  # never written: only names the sandbox folder
    with pytest.raises(AssertionError, match="exited 2"):
        _run_console(sandbox, Block(page, 1, "console", "$ bellmanrl chain Wether"))
    with pytest.raises(AssertionError, match="expected the one-line error"):
        _run_console(sandbox, Block(page, 1, "console", "$ bellmanrl chain Weather\nbellmanrl: error: x"))
    _run_console(sandbox, Block(page, 1, "console", "$ bellmanrl chain Wether\nbellmanrl: error: unknown"))
    with pytest.raises(pytest.fail.Exception, match="NameError"):
        _run_python(sandbox, Block(page, 1, "python", "x = undefined_name"))
    _run_python(sandbox, Block(page, 5, "python", "y = 1"))
    _run_python(sandbox, Block(page, 9, "python", "assert y == 1  # one namespace per page"))


def test_sphinx_roles_become_code() -> None:
    import importlib.util

    spec = importlib.util.spec_from_file_location("sphinx_roles", ROOT / "docs" / "_hooks" / "sphinx_roles.py")
    roles = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(roles)
    assert roles.plain_roles("a :class:`~bellmanrl.mdp.TabularMDP` b") == "a `TabularMDP` b"
    assert roles.plain_roles(":func:`bellmanrl.mdp.greedy`, :mod:`~x.y`") == "`bellmanrl.mdp.greedy`, `y`"
    assert roles.plain_roles(":meth:`the checkpoint <Run.checkpoint>`") == "`the checkpoint`"
    assert roles.plain_roles("``code`` and `x`") == "``code`` and `x`"
