"""MkDocs hooks: pages generated from the code and from recorded benchmark output.

Two markers are replaced when a page is rendered, so the site cannot drift from what the
code does or from what a benchmark recorded:

- ``<!-- cli-reference -->`` becomes the reference of every ``bellmanrl`` command, read from
  the argparse parsers of :mod:`bellmanrl.cli` (the same parsers ``--help`` prints);
- ``<!-- benchmark-table: NAME.json -->`` becomes the table of a JSON file under
  ``docs/benchmarks/data/``, as written by a benchmark script's ``--json PATH`` option
  (``benchmarks/_record.py`` defines the format: metadata plus a list of rows).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "docs" / "benchmarks" / "data"

_BENCH_MARKER = re.compile(r"<!-- benchmark-table: ([\w.-]+\.json) -->")


def on_page_markdown(markdown: str, page, config, files) -> str:
    """Replace the markers of a page by their generated markdown."""
    if "<!-- cli-reference -->" in markdown:
        markdown = markdown.replace("<!-- cli-reference -->", cli_reference())
    return _BENCH_MARKER.sub(lambda m: benchmark_table(DATA / m.group(1)), markdown)


# --- the command reference -------------------------------------------------------------------

def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def _option_row(action: argparse.Action) -> str:
    if action.option_strings:
        names = ", ".join(f"`{o}`" for o in action.option_strings)
        if action.nargs != 0:
            names += f" `{action.metavar or action.dest.upper()}`"
    else:
        names = f"`{action.metavar or action.dest}`"
    # argparse expands %-placeholders in help strings; do the same
    text = (action.help or "").replace("%(default)s", str(action.default)).replace("%%", "%")
    parts = [text.replace("|", "\\|").replace("\n", " ").strip()]
    if action.choices and not isinstance(action, argparse._SubParsersAction):
        parts.append("Choices: " + ", ".join(f"`{c}`" for c in action.choices) + ".")
    default = action.default
    if action.option_strings and default not in (None, False, [], argparse.SUPPRESS) and "default" not in text:
        parts.append(f"Default: `{default}`.")
    if parts[0] and parts[0][-1] not in ".:;" and len(parts) > 1:
        parts[0] += "."
    return f"| {names} | {' '.join(p for p in parts if p)} |"


def _command_section(name: str, parser: argparse.ArgumentParser, level: int) -> list[str]:
    lines = [f"{'#' * level} `{name}`", ""]
    if parser.description:
        lines += [parser.description.replace("%%", "%"), ""]
    usage = parser.format_usage().rstrip().removeprefix("usage: ").splitlines()
    usage = [usage[0], *(u.removeprefix(" " * len("usage: ")) for u in usage[1:])]
    lines += ["```text", *usage, "```", ""]
    rows = [_option_row(a) for a in parser._actions
            if not isinstance(a, (argparse._HelpAction, argparse._SubParsersAction))]
    if rows:
        lines += ["| argument | meaning |", "|---|---|", *rows, ""]
    if parser.epilog:
        lines += ["```text", parser.epilog.strip().replace("%%", "%"), "```", ""]
    for sub_name, sub in _subparsers(parser).items():
        lines += _command_section(f"{name} {sub_name}", sub, level + 1)
    return lines


def cli_reference() -> str:
    """Every command of ``bellmanrl`` with its usage and options, from the parsers themselves."""
    src = str(ROOT / "src")
    if src not in sys.path:
        sys.path.insert(0, src)
    from bellmanrl.cli.main import build_parser

    parser = build_parser()
    parser.prog = "bellmanrl"
    commands = _subparsers(parser)
    lines = ["| command | what it does |", "|---|---|"]
    helps = {}
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {c.dest: c.help or "" for c in action._choices_actions}
    lines += [f"| [`bellmanrl {n}`](#bellmanrl-{n}) | {helps.get(n, '').replace('%%', '%')} |" for n in commands]
    lines.append("")
    for name, sub in commands.items():
        lines += _command_section(f"bellmanrl {name}", sub, 2)
    return "\n".join(lines)


# --- benchmark tables ------------------------------------------------------------------------

def _cell(value) -> str:
    if isinstance(value, float):
        return f"{value:,.4g}" if abs(value) < 1e4 else f"{value:,.0f}"
    if isinstance(value, (list, tuple)):
        return ", ".join(_cell(v) for v in value)
    return str(value).replace("|", "\\|")


def benchmark_table(path: Path) -> str:
    """A recorded benchmark run as markdown: when and where it ran, then one row per measure."""
    if not path.exists():
        raise FileNotFoundError(f"benchmark record {path} is missing (write it with the script's --json)")
    record = json.loads(path.read_text())
    meta = record["meta"]
    rows = record["rows"]
    columns = list(dict.fromkeys(k for row in rows for k in row))
    machine = meta.get("machine", {})
    head = (f"Recorded {meta['started']} to {meta['finished']} UTC by `{meta['command']}` on "
            f"{machine.get('cpu', 'unknown CPU')} ({machine.get('cpus', '?')} CPUs, Python "
            f"{machine.get('python', '?')}); load average {meta.get('load_start', '?')} at the start, "
            f"{meta.get('load_end', '?')} at the end.")
    if meta.get("source"):
        head += f" ({meta['source']}.)"
    lines = [head, "", "| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(_cell(row.get(c, "")) for c in columns) + " |" for row in rows]
    return "\n".join(lines) + "\n"
