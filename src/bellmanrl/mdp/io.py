"""Model, chain and policy files: human-writable JSON or TOML for small models, ``.npz`` for large.

Model file (JSON or TOML; keys are the same)::

    name = "machine"                 # optional
    gamma = 0.9
    states = ["ok", "worn", "broken"]   # labels, or a count: states = 3
    actions = ["run", "repair"]         # labels, or a count
    terminal = []                    # optional: labels or indices
    terminal_values = {}             # optional, the utility convention: {terminal label: fixed value}
    initial = "ok"                   # optional: one state, a list of states (uniform over them),
                                     # or S probabilities summing to 1 (default: uniform over non-terminal)
    transitions = [                  # one row per (s, a, s'): [s, a, s', p] or [s, a, s', p, r]
      ["ok",   "run",    "ok",     0.8, 10.0],
      ["ok",   "run",    "worn",   0.2, 10.0],
      ...
    ]

``terminal_values`` (a table from terminal states to numbers, or a list with one number per
entry of ``terminal``) switches to the utility convention of
:class:`~bellmanrl.mdp.TabularMDP`: those states keep that value, and reaching them is
discounted like any other move. Without it, terminal states have value 0.

``s``, ``a`` and ``s'`` are labels or indices. Rows are numbered from 1 in error messages
(``row 7: probability -0.2 ...``); the probabilities of each ``(s, a)`` must sum to 1 and
terminal states need no rows. Errors the model's own validation finds come back with the
file name and, where it applies, the rows involved.

``.npz`` files hold the CSR arrays of :class:`~bellmanrl.mdp.TabularMDP` (``indptr``,
``indices``, ``data``, ``reward``) and ``gamma``, ``terminal``, ``initial``, the labels.

Chain file: ``states = [...]`` and ``P = [[...], ...]`` (rows sum to 1), optional ``name``; or,
for a large sparse chain, ``states`` (labels or a count) and ``transitions = [[s, s', p], ...]``
(one row per nonzero entry), streamed like a model's rows.

Policy file (:func:`load_policy`): a JSON list of actions (indices or labels), a JSON list
of distributions (one list of action probabilities per state), either optionally under a
``"policy"`` key; or a text file of arrows/letters (``LDRU...``, as ``parse_policy`` reads).
"""

from __future__ import annotations

import json
import math
from array import array
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp

from bellmanrl.errors import ModelError, ModelFileError, PolicyError
from bellmanrl.resources import check_memory
from bellmanrl.textfiles import parse_json, parse_toml, read_text
from bellmanrl.mdp.model import AUTO_SPARSE_ENTRIES, DEFAULT_ATOL, TabularMDP, policy_matrix, validate_csr_arrays

__all__ = ["FORMAT", "load_chain", "load_model", "load_policy", "read_table", "save_model"]

#: ``format`` tag written into model files (optional when reading).
FORMAT = "bellmanrl-mdp-1"
TEXT_SUFFIXES = (".json", ".toml")


# ---------------------------------------------------------------------- reading the table
def read_table(path: str | Path) -> dict[str, Any]:
    """Parse a JSON or TOML file into a dict (by suffix; JSON is tried for other suffixes)."""
    path = Path(path)
    if not path.is_file() and not path.is_dir():
        raise ModelFileError(f"{path}: no such file")
    text = read_text(path)
    data = parse_toml(text, path) if path.suffix.lower() == ".toml" else parse_json(text, path)
    if not isinstance(data, dict):
        raise ModelFileError(f"{path}: expected a table/object at the top level, got {type(data).__name__}")
    return data


def _names(value: Any, key: str, path: Path) -> tuple[str, ...]:
    if value is None:
        raise ModelFileError(f"{path}: missing key {key!r} (a list of labels or a count)")
    if isinstance(value, bool):
        raise ModelFileError(f"{path}: {key!r} must be a list of labels or a count, got {_short(value)}")
    if isinstance(value, int):
        if value < 1:
            raise ModelFileError(f"{path}: {key!r} count must be >= 1, got {value}")
        check_memory(100.0 * value, f"{path}: {key} = {value} (a label for each)")
        return tuple(str(i) for i in range(value))
    if isinstance(value, list) and value:
        labels = tuple(str(v) for v in value)
        if len(set(labels)) != len(labels):
            dup = next(x for x in labels if labels.count(x) > 1)
            raise ModelFileError(f"{path}: {key!r} repeats the label {dup!r}")
        return labels
    raise ModelFileError(f"{path}: {key!r} must be a non-empty list of labels or a count, got {_short(value)}")


def _resolver(labels: Sequence[str], what: str):
    lookup = {lab: i for i, lab in enumerate(labels)}
    n = len(labels)

    def resolve(x: Any) -> int:
        if isinstance(x, str):
            if x in lookup:
                return lookup[x]
            raise ValueError(f"unknown {what} {_short(x)} (known: {', '.join(labels[:10])}{', ...' if n > 10 else ''})")
        if isinstance(x, bool) or not isinstance(x, (int, float)) or (isinstance(x, float) and not x.is_integer()):
            raise ValueError(f"{what} must be a label or an index, got {_short(x)}")
        i = int(x)
        if not 0 <= i < n:
            raise ValueError(f"{what} index {i} is out of range 0..{n - 1}")
        return i

    return resolve


def _number(x: Any, what: str) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise ValueError(f"{what} must be a number, got {_short(x)}")
    try:
        return float(x)
    except OverflowError:
        raise ValueError(f"{what} {_short(x)} is too large for a float") from None


def _short(x: Any, limit: int = 60) -> str:
    """``repr(x)`` cut to ``limit`` characters, for messages about huge values."""
    try:
        text = repr(x)
    except ValueError:  # an int too long to print
        return f"an integer of about {x.bit_length() * 0.30103:.0f} digits"
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _state_set(value: Any, resolve, key: str, path: Path) -> list[int]:
    items = value if isinstance(value, list) else [value]
    try:
        return [resolve(x) for x in items]
    except ValueError as exc:
        raise ModelFileError(f"{path}: {key}: {exc}") from None


def _initial(value: Any, S: int, resolve, path: Path) -> np.ndarray | None:
    if value is None:
        return None
    if isinstance(value, dict):
        d = np.zeros(S)
        for k, p in value.items():
            try:
                try:
                    i = resolve(k)  # a label (TOML/JSON keys are strings)
                except ValueError:
                    if not k.isdigit():
                        raise
                    i = resolve(int(k))
                d[i] = _number(p, "initial probability")
            except ValueError as exc:
                raise ModelFileError(f"{path}: initial: {exc}") from None
        return d
    numeric = isinstance(value, list) and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in value)
    if numeric and len(value) == S and all(0 <= x <= 1 for x in value) and abs(sum(value) - 1.0) <= 1e-8:
        return np.asarray(value, dtype=np.float64)  # probabilities per state
    if isinstance(value, list) and not value:
        raise ModelFileError(f"{path}: initial: an empty list names no start state")
    starts = _state_set(value, resolve, "initial", path)  # one state or a list of states: uniform over them
    d = np.zeros(S)
    d[starts] = 1.0 / len(starts)
    return d


def _count(value: Any) -> int:
    if isinstance(value, int) and not isinstance(value, bool):
        return max(value, 0)
    return len(value) if isinstance(value, list) else 0


def model_bytes(S: int, A: int, nnz: int) -> float:
    """Estimated peak bytes of building a :class:`TabularMDP` with ``S`` states, ``A`` actions, ``nnz`` transitions.

    Labels (~100 bytes a state), the per-(s, a) arrays (expected rewards, row pointers,
    masks: ~64 bytes), the per-transition arrays (CSR copies, rewards, sampling sums: ~160
    bytes), and the dense ``(S, A, S)`` copies a small model keeps (``sparse="auto"``).
    """
    dense = 3 * 8.0 * S * A * S if S * A * S <= AUTO_SPARSE_ENTRIES else 0.0
    return 100.0 * (S + A) + 64.0 * S * A + 160.0 * nnz + dense


def _check_model_size(states: Any, actions: Any, nnz: int, path: Path) -> None:
    """Refuse, before building anything, a model whose size would not fit in memory."""
    S, A = _count(states), _count(actions)
    check_memory(model_bytes(S, A, max(nnz, S * A)), f"{path}: a model of {S} states and {A} actions")


#: Bytes held per transition row while a model file is read (two int64 keys, two float64 values).
ROW_BYTES = 32


def _model_source(path: Path, needs: tuple[str, ...] = ("states", "actions")) -> tuple[dict[str, Any], Any]:
    """The file's top-level table and its ``transitions`` (a list, or an iterator over the rows).

    A JSON file is read as a stream (:class:`~bellmanrl.jsonstream.JsonStream`): when
    ``states`` and ``actions`` come before ``transitions`` (as :func:`save_model` writes them),
    (the keys in ``needs``) the rows are handed out one at a time and the keys after them are added to the table once
    the rows are read, so a file of hundreds of megabytes needs little more than the arrays
    the model is built from. A TOML file (and a JSON file listing its states after its rows) is
    parsed whole.
    """
    if path.suffix.lower() != ".json":
        data = read_table(path)
        return data, data.get("transitions")
    from bellmanrl.jsonstream import JsonStream

    if not path.is_file() and not path.is_dir():
        raise ModelFileError(f"{path}: no such file")
    js = JsonStream(path)
    try:
        if js.peek() != "{":
            found = js.value() if js.peek() else None
            raise ModelFileError(f"{path}: expected a table/object at the top level, got {type(found).__name__}")
        js.expect("{")
        data: dict[str, Any] = {}
        if js.peek() == "}":
            js.expect("}")
            js.end()
            js.close()
            return data, None
        while True:
            key = js.key()
            if key == "transitions" and js.peek() == "[" and all(k in data for k in needs):
                return data, _rows_then_rest(js, data)
            data[key] = js.value()
            if js.expect(",}") == "}":
                js.end()
                js.close()
                return data, data.get("transitions")
    except BaseException:
        js.close()
        raise


def _check_format(data: dict[str, Any], path: Path) -> None:
    fmt = data.get("format", FORMAT)
    if fmt != FORMAT:
        raise ModelFileError(f"{path}: format {_short(fmt)} is not {FORMAT!r}")


def _rows_then_rest(js, data: dict[str, Any]):
    """Yield the rows of ``transitions``; then read the keys after them into ``data`` and close."""
    try:
        yield from js.elements()
        while js.expect(",}") == ",":
            key = js.key()
            data[key] = js.value()
        js.end()
    finally:
        js.close()


def load_model(path: str | Path) -> TabularMDP:
    """Read a :class:`TabularMDP` from a ``.json``, ``.toml`` or ``.npz`` model file.

    A JSON file is streamed (its rows are never all held as Python objects), so a file of
    hundreds of megabytes loads in a few times its size; the memory a model needs is
    estimated before it is built and a model that would not fit is refused with the estimate.

    Raises
    ------
    ModelFileError
        With the file name and the offending row (``row 7: probability -0.2 ... is negative``),
        key, or the model-validation message.
    """
    path = Path(path)
    if path.suffix.lower() == ".npz":
        return _load_npz(path)
    data, rows = _model_source(path)
    _check_format(data, path)
    streamed = rows is not None and not isinstance(rows, list)
    if streamed:  # the row count is known only once they are read: bound it by the file's size
        check_memory(ROW_BYTES * path.stat().st_size / 10, f"{path}: reading its rows")
    _check_model_size(data.get("states"), data.get("actions"), len(rows) if isinstance(rows, list) else 0, path)
    states = _names(data.get("states"), "states", path)
    actions = _names(data.get("actions"), "actions", path)
    S, A = len(states), len(actions)
    s_of, a_of = _resolver(states, "state"), _resolver(actions, "action")
    if not streamed and (not isinstance(rows, list) or not rows):
        raise ModelFileError(f"{path}: missing or empty 'transitions' (rows [s, a, s', p] or [s, a, s', p, r])")

    # One row at a time into flat arrays (32 bytes a row); what needs all rows is checked after.
    keys_sa, keys_s2, probs, rewards = array("q"), array("q"), array("d"), array("d")
    for n, row in enumerate(rows, start=1):
        try:
            if not isinstance(row, list) or len(row) not in (4, 5):
                raise ValueError(f"expected [s, a, s', p] or [s, a, s', p, r], got {_short(row)}")
            s, a, s2 = s_of(row[0]), a_of(row[1]), s_of(row[2])
            p = _number(row[3], "probability")
            r = _number(row[4], "reward") if len(row) == 5 else 0.0
            if math.isnan(p) or p < 0 or p > 1 + DEFAULT_ATOL or not math.isfinite(r):
                where = f"({states[s]}, {actions[a]} -> {states[s2]})"
                if math.isnan(p) or p < 0 or p > 1 + DEFAULT_ATOL:
                    raise ValueError(f"probability {p} of {where} is {'NaN' if math.isnan(p) else 'outside [0, 1]'}")
                raise ValueError(f"reward {r} of {where} is not finite")
        except ValueError as exc:
            raise ModelFileError(f"{path}: row {n}: {exc}") from None
        keys_sa.append(s * A + a)
        keys_s2.append(s2)
        probs.append(p)
        rewards.append(r)
    if not keys_sa:
        raise ModelFileError(f"{path}: missing or empty 'transitions' (rows [s, a, s', p] or [s, a, s', p, r])")
    _check_format(data, path)  # again: the keys after a streamed 'transitions' are read now
    if "gamma" not in data:
        raise ModelFileError(f"{path}: missing key 'gamma' (the discount, in [0, 1])")
    sa, s2 = np.frombuffer(keys_sa, dtype=np.int64), np.frombuffer(keys_s2, dtype=np.int64)
    p_arr, r_arr = np.frombuffer(probs, dtype=np.float64), np.frombuffer(rewards, dtype=np.float64)
    check_memory(model_bytes(S, A, sa.size), f"{path}: a model of {S} states, {A} actions and {sa.size} transitions")
    terminal = np.zeros(S, dtype=bool)
    if data.get("terminal") is not None:
        terminal[_state_set(data["terminal"], s_of, "terminal", path)] = True
    _check_rows(path, states, actions, terminal, sa, s2, p_arr, r_arr)

    P = sp.csr_matrix((p_arr, (sa, s2)), shape=(S * A, S))
    R = sp.csr_matrix((r_arr, (sa, s2)), shape=(S * A, S))
    sums = np.asarray(P.sum(axis=1)).ravel()
    off = (np.abs(sums - 1.0) > DEFAULT_ATOL) & ~np.repeat(terminal, A)
    if off.any():
        k = int(np.flatnonzero(off)[0])
        s, a = divmod(k, A)
        listed = np.flatnonzero(sa == k) + 1
        which = f"rows {', '.join(map(str, listed[:20]))}" if listed.size else "no rows"
        raise ModelFileError(
            f"{path}: {which} for (s={states[s]}, a={actions[a]}): probabilities sum to {sums[k]:.12g}, not 1"
        )
    if S * A * S <= AUTO_SPARSE_ENTRIES:
        P, R = P.toarray().reshape(S, A, S), R.toarray().reshape(S, A, S)
    initial = _initial(data.get("initial"), S, s_of, path)
    values = _terminal_value_table(data.get("terminal_values"), data.get("terminal"), S, s_of, terminal, path)
    name = data.get("name")
    if name is not None and not isinstance(name, str):
        raise ModelFileError(f"{path}: 'name' must be a string, got {_short(name)}")
    try:
        return TabularMDP(P, R, data["gamma"], terminal=terminal, initial=initial, state_labels=states,
                          action_labels=actions, name=data.get("name") or path.stem, terminal_values=values)
    except ModelError as exc:
        raise ModelFileError(f"{path}: {exc}") from None


def _check_rows(path: Path, states, actions, terminal: np.ndarray, sa: np.ndarray, s2: np.ndarray,
                p: np.ndarray, r: np.ndarray) -> None:
    """The checks that need every row: a reward leaving a terminal state, a repeated (s, a, s')."""
    A = len(actions)
    bad = terminal[sa // A] & (r != 0.0) & (p > 0)
    if bad.any():
        n = int(np.flatnonzero(bad)[0])
        raise ModelFileError(f"{path}: row {n + 1}: terminal state {states[sa[n] // A]!r} has outgoing reward "
                             f"{r[n]}; put it on the transition into it")
    code = sa * len(states) + s2
    order = np.argsort(code, kind="stable")
    repeats = np.flatnonzero(code[order][1:] == code[order][:-1])
    if repeats.size:
        later = int(order[repeats + 1].min())
        first = int(np.flatnonzero(code == code[later])[0])
        s, a = divmod(int(sa[later]), A)
        where = f"({states[s]}, {actions[a]} -> {states[s2[later]]})"
        raise ModelFileError(f"{path}: row {later + 1}: {where} repeats row {first + 1}")


def _terminal_value_table(value: Any, listed: Any, S: int, resolve, terminal: np.ndarray, path: Path) -> np.ndarray | None:
    """``terminal_values``: a table {state: value} or a list aligned with ``terminal``; ``None`` if absent."""
    if value is None:
        return None
    out = np.zeros(S)
    try:
        if isinstance(value, dict):
            pairs = list(value.items())
        elif isinstance(value, list):
            names = listed if isinstance(listed, list) else ([] if listed is None else [listed])
            if len(value) != len(names):
                raise ValueError(f"a list needs one value per entry of 'terminal' ({len(names)}), got {len(value)}")
            pairs = list(zip(names, value))
        else:
            raise ValueError(f"expected a table {{state: value}} or a list, got {_short(value)}")
        for k, v in pairs:
            try:
                i = resolve(k)
            except ValueError:
                if not (isinstance(k, str) and k.isdigit()):
                    raise
                i = resolve(int(k))
            if not terminal[i]:
                raise ValueError(f"state {k!r} is not listed in 'terminal'")
            out[i] = _number(v, "terminal value")
            if not math.isfinite(out[i]):
                raise ValueError(f"terminal value of {k!r} is not finite")
    except ValueError as exc:
        raise ModelFileError(f"{path}: terminal_values: {exc}") from None
    return out


#: Members of a ``.npz`` model: the shapes they must have (``S``, ``A``, ``N`` stored transitions) and kinds.
NPZ_MEMBERS = {
    "n_states": ((), "iu"), "n_actions": ((), "iu"), "gamma": ((), "iuf"), "indptr": (("SA+1",), "iu"),
    "indices": (("N",), "iu"), "data": (("N",), "iuf"), "reward": (("N",), "iuf"), "terminal": (("S",), "biu"),
    "initial": (("S",), "iuf"), "terminal_values": (("S",), "iuf"), "state_labels": (("S",), "U"),
    "action_labels": (("A",), "U"), "name": ((), "U"), "format": ((), "U"),
}
NPZ_REQUIRED = ("n_states", "n_actions", "indptr", "indices", "data", "reward", "gamma")


def _npz_headers(path: Path) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """``{member: (shape, dtype)}`` of a ``.npz`` file, read from the ``.npy`` headers alone.

    Nothing is decompressed, so a 1 KB file claiming a 1 TB array costs nothing to reject.
    """
    import zipfile

    try:
        with zipfile.ZipFile(path) as zf:
            out = {}
            for info in zf.infolist():
                if not info.filename.endswith(".npy"):
                    continue
                with zf.open(info) as fh:
                    version = np.lib.format.read_magic(fh)
                    read = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
                    shape, _, dtype = read(fh)
                out[info.filename[:-4]] = (tuple(int(n) for n in shape), np.dtype(dtype))
            return out
    except (zipfile.BadZipFile, OSError, ValueError, EOFError, KeyError, TypeError, SyntaxError) as exc:
        raise ModelFileError(f"{path}: not a readable .npz file: {exc}") from None


def _check_npz_members(path: Path, headers: dict) -> None:
    """Dtype kinds and ranks of every known member, and the memory of loading them, before loading any."""
    missing = [k for k in NPZ_REQUIRED if k not in headers]
    if missing:
        raise ModelFileError(f"{path}: missing array(s) {', '.join(missing)} "
                             f"(a bellmanrl .npz model has {', '.join(NPZ_REQUIRED)})")
    total = 0.0
    for key, (shape, dtype) in headers.items():
        if key not in NPZ_MEMBERS:
            continue
        want, kinds = NPZ_MEMBERS[key]
        if dtype.kind not in kinds:
            kind = {"O": "Python objects", "U": "text", "S": "bytes", "b": "booleans", "c": "complex numbers"}.get(dtype.kind, str(dtype))
            raise ModelFileError(f"{path}: {key!r} holds {kind}, expected "
                                 f"{'text' if kinds == 'U' else 'numbers'}")
        if len(shape) != len(want):
            raise ModelFileError(f"{path}: {key!r} has shape {shape}, expected a "
                                 f"{'scalar' if not want else f'{len(want)}-d array'}")
        total += float(np.prod(shape, dtype=np.float64)) * dtype.itemsize
    check_memory(3 * total, f"{path}: loading its arrays")


def _npz_count(z, key: str, path: Path) -> int:
    n = int(z[key])
    if n < 1:
        raise ModelFileError(f"{path}: {key!r} must be >= 1, got {n}")
    return n


def _load_npz(path: Path) -> TabularMDP:
    if not path.is_file():
        raise ModelFileError(f"{path}: no such file")
    _check_npz_members(path, _npz_headers(path))
    try:
        z = np.load(path, allow_pickle=False)
    except Exception as exc:  # zipfile/np errors: not an npz of ours
        raise ModelFileError(f"{path}: not a readable .npz file: {exc}") from None
    S, A = _npz_count(z, "n_states", path), _npz_count(z, "n_actions", path)
    indptr, indices, data, reward = z["indptr"], z["indices"], z["data"], z["reward"]
    if indptr.shape != (S * A + 1,) or indices.shape != data.shape or reward.shape != data.shape:
        raise ModelFileError(f"{path}: CSR arrays do not fit S={S}, A={A} (indptr needs S*A+1 entries; data, indices, reward one per transition)")
    try:
        validate_csr_arrays(indptr, indices, data, (S * A, S), "CSR arrays")
    except ModelError as exc:
        raise ModelFileError(f"{path}: {exc}") from None
    check_memory(model_bytes(S, A, data.size), f"{path}: a model of {S} states and {A} actions")
    for key, n in (("terminal", S), ("initial", S), ("terminal_values", S), ("state_labels", S), ("action_labels", A)):
        if key in z.files and z[key].shape != (n,):
            raise ModelFileError(f"{path}: {key!r} has {z[key].size} entries, expected {n}")
    P = sp.csr_matrix((data, indices, indptr), shape=(S * A, S))
    R = sp.csr_matrix((reward, indices, indptr), shape=(S * A, S))
    labels = {k: [str(x) for x in z[k]] if k in z.files else None for k in ("state_labels", "action_labels")}
    try:
        return TabularMDP(
            P,
            R,
            float(z["gamma"]),
            terminal=z["terminal"].astype(bool) if "terminal" in z.files else None,
            initial=z["initial"] if "initial" in z.files else None,
            state_labels=labels["state_labels"],
            action_labels=labels["action_labels"],
            name=str(z["name"]) if "name" in z.files else path.stem,
            terminal_values=z["terminal_values"] if "terminal_values" in z.files else None,
        )
    except ModelError as exc:
        raise ModelFileError(f"{path}: {exc}") from None


# ---------------------------------------------------------------------- writing
def _toml(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    if isinstance(v, str):
        return json.dumps(v)  # a JSON string is a TOML basic string
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{json.dumps(str(k))} = {_toml(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {v!r} to TOML")


def _is_default(labels: Sequence[str]) -> bool:
    return tuple(labels) == tuple(str(i) for i in range(len(labels)))


def model_table(mdp: TabularMDP) -> dict[str, Any]:
    """The model as the dict a JSON/TOML model file holds (rows use labels unless they are indices)."""
    st = list(mdp.state_labels)
    ac = list(mdp.action_labels)
    st_name = (lambda i: i) if _is_default(st) else (lambda i: st[i])
    ac_name = (lambda i: i) if _is_default(ac) else (lambda i: ac[i])
    rows = []
    for s, a, s2, p, r in mdp.transitions():
        if mdp.terminal[s]:
            continue  # terminal rows are implicit
        rows.append([st_name(s), ac_name(a), st_name(s2), p, r])
    table: dict[str, Any] = {"format": FORMAT}
    if mdp.name:
        table["name"] = str(mdp.name)
    table["gamma"] = mdp.gamma
    table["states"] = mdp.n_states if _is_default(st) else st
    table["actions"] = mdp.n_actions if _is_default(ac) else ac
    table["terminal"] = [st_name(int(s)) for s in np.flatnonzero(mdp.terminal)]
    if mdp.terminal_values is not None:
        table["terminal_values"] = {str(st_name(int(s))): float(mdp.terminal_values[s]) for s in np.flatnonzero(mdp.terminal)}
    table["initial"] = [float(x) for x in mdp.initial]
    table["transitions"] = rows
    return table


def save_model(mdp: TabularMDP, path: str | Path) -> Path:
    """Write ``mdp`` to ``path``: ``.json`` or ``.toml`` (readable rows) or ``.npz`` (CSR arrays).

    Reading the file back with :func:`load_model` gives the same arrays (probabilities and
    rewards are written with ``repr``, which round-trips floats exactly). The grid layout
    is not stored.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".npz":
        csr = mdp.P_csr
        np.savez_compressed(
            path,
            format=np.array(FORMAT),
            n_states=np.array(mdp.n_states),
            n_actions=np.array(mdp.n_actions),
            indptr=csr.indptr,
            indices=csr.indices,
            data=csr.data,
            reward=np.array([r for *_, r in mdp.transitions()], dtype=np.float64),
            gamma=np.array(mdp.gamma),
            terminal=mdp.terminal,
            initial=mdp.initial,
            state_labels=np.array(mdp.state_labels, dtype=str),
            action_labels=np.array(mdp.action_labels, dtype=str),
            name=np.array(mdp.name or ""),
            **({} if mdp.terminal_values is None else {"terminal_values": mdp.terminal_values}),
        )
        return path
    table = model_table(mdp)
    if suffix == ".json":
        rows = table.pop("transitions")
        head = json.dumps(table, indent=2)[:-2]  # drop the closing "\n}"
        body = ",\n".join("    " + json.dumps(r) for r in rows)
        path.write_text(f"{head},\n  \"transitions\": [\n{body}\n  ]\n}}\n", encoding="utf-8")
    elif suffix == ".toml":
        rows = table.pop("transitions")
        lines = [f"{k} = {_toml(v)}" for k, v in table.items()]
        lines.append("transitions = [")
        lines += [f"  {_toml(r)}," for r in rows]
        lines.append("]")
        path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    else:
        raise ModelFileError(f"{path}: unknown model file type {path.suffix!r}; use .json, .toml or .npz")
    return path


# ---------------------------------------------------------------------- chains
def load_chain(path: str | Path):
    """Read a :class:`~bellmanrl.mdp.chain.MarkovChain` from JSON/TOML: ``states`` and ``P``."""
    from bellmanrl.mdp.chain import MarkovChain

    path = Path(path)
    data, rows = _model_source(path, needs=("states",))
    if rows is not None:
        return _sparse_chain(path, data, rows)
    P = data.get("P")
    if P is None:
        raise ModelFileError(f"{path}: missing key 'P' (the transition matrix, one list per state) or "
                             "'transitions' (rows [s, s', p] of a sparse chain)")
    states = data.get("states")
    labels = list(_names(states, "states", path)) if states is not None else None
    if not isinstance(P, list) or not all(isinstance(r, list) for r in P):
        raise ModelFileError(f"{path}: 'P' must be a list of rows")
    for i, row in enumerate(P, start=1):
        if len(row) != len(P):
            raise ModelFileError(f"{path}: row {i} of P has {len(row)} entries, expected {len(P)}")
        for x in row:
            if isinstance(x, bool) or not isinstance(x, (int, float)):
                raise ModelFileError(f"{path}: row {i} of P has {_short(x)}, not a number")
    try:
        return MarkovChain(P, state_labels=labels, name=data.get("name") or path.stem)
    except ModelError as exc:
        raise ModelFileError(f"{path}: {exc}") from None


def _sparse_chain(path: Path, data: dict[str, Any], rows):
    """A sparse :class:`~bellmanrl.mdp.chain.MarkovChain` from ``states`` and rows ``[s, s', p]``."""
    from bellmanrl.mdp.chain import MarkovChain

    if data.get("P") is not None:
        raise ModelFileError(f"{path}: give the chain as 'P' or as 'transitions', not both")
    if isinstance(rows, list):
        _check_model_size(data.get("states"), 1, len(rows), path)
    else:
        check_memory(ROW_BYTES * path.stat().st_size / 8, f"{path}: reading its rows")
    states = _names(data.get("states"), "states", path)
    s_of = _resolver(states, "state")
    src, dst, probs = array("q"), array("q"), array("d")
    for n, row in enumerate(rows, start=1):
        try:
            if not isinstance(row, list) or len(row) != 3:
                raise ValueError(f"expected [s, s', p], got {_short(row)}")
            s, s2, p = s_of(row[0]), s_of(row[1]), _number(row[2], "probability")
        except ValueError as exc:
            raise ModelFileError(f"{path}: row {n}: {exc}") from None
        src.append(s)
        dst.append(s2)
        probs.append(p)
    S = len(states)
    i, j = np.frombuffer(src, dtype=np.int64), np.frombuffer(dst, dtype=np.int64)
    code = i * S + j
    order = np.argsort(code, kind="stable")
    repeats = np.flatnonzero(code[order][1:] == code[order][:-1])
    if repeats.size:
        later = int(order[repeats + 1].min())
        first = int(np.flatnonzero(code == code[later])[0])
        raise ModelFileError(f"{path}: row {later + 1}: ({states[i[later]]} -> {states[j[later]]}) repeats row {first + 1}")
    P = sp.csr_matrix((np.frombuffer(probs, dtype=np.float64), (i, j)), shape=(S, S))
    name = data.get("name")
    if name is not None and not isinstance(name, str):
        raise ModelFileError(f"{path}: 'name' must be a string, got {_short(name)}")
    try:
        return MarkovChain(P, state_labels=states, name=name or path.stem)
    except ModelError as exc:
        raise ModelFileError(f"{path}: {exc}") from None


# ---------------------------------------------------------------------- policies
def load_policy(path: str | Path, mdp: TabularMDP) -> np.ndarray:
    """Read a policy for ``mdp``: ``(S,)`` action indices, or an ``(S, A)`` matrix for a stochastic one.

    JSON: a list of actions (indices, labels, or arrow letters) or of distributions, possibly
    under ``"policy"``. Any other file: text of arrows or letters read by
    :func:`bellmanrl.mdp.policy.parse_policy`; for a grid with solid cells the text may
    include a character for each solid cell too (it is skipped).

    Raises
    ------
    ModelFileError
        Naming the file and what does not fit the model.
    """
    from bellmanrl.mdp.policy import parse_policy

    path = Path(path)
    if not path.is_file():
        raise ModelFileError(f"{path}: no such file")
    try:
        if path.suffix.lower() in TEXT_SUFFIXES:
            data = read_table(path) if path.suffix.lower() == ".toml" else parse_json(read_text(path), path)
            if isinstance(data, dict):
                if "policy" not in data:
                    raise ModelFileError(f"{path}: expected a list or a 'policy' key")
                data = data["policy"]
            if not isinstance(data, list) or len(data) != mdp.n_states:
                n = len(data) if isinstance(data, list) else "no"
                raise ModelFileError(f"{path}: policy has {n} entries, the model has {mdp.n_states} states")
            if all(isinstance(x, list) for x in data):
                if any(len(x) != mdp.n_actions or not all(isinstance(p, (int, float)) and not isinstance(p, bool) for p in x)
                       for x in data):
                    raise ModelFileError(f"{path}: a stochastic policy needs {mdp.n_actions} numbers (one per action) "
                                         "in every row")
                try:
                    matrix = np.asarray(data, dtype=np.float64)
                except OverflowError:
                    raise ModelFileError(f"{path}: a policy probability is too large for a float") from None
                return policy_matrix(matrix, mdp.n_states, mdp.n_actions)
            out = []
            resolve = _resolver(mdp.action_labels, "action")
            for s, x in enumerate(data):
                try:
                    out.append(resolve(x))
                except ValueError:
                    if isinstance(x, str) and len(x) == 1:
                        out.append(int(parse_policy(x, action_labels=mdp.action_labels)[0]))
                    else:
                        raise ModelFileError(f"{path}: entry {s} ({mdp.state_labels[s]}): unknown action {_short(x)}") from None
            return policy_matrix(np.asarray(out, dtype=np.int64), mdp.n_states, mdp.n_actions).argmax(axis=1)
        text = read_text(path)
        pi = parse_policy(text, action_labels=mdp.action_labels)
        lay = mdp.layout
        if lay is not None and pi.size == lay.rows * lay.cols != mdp.n_states:
            keep = lay.cell_of_state[:, 0] * lay.cols + lay.cell_of_state[:, 1]
            pi = pi[keep]
        if pi.size != mdp.n_states:
            raise ModelFileError(f"{path}: policy has {pi.size} moves, the model has {mdp.n_states} states")
        return pi
    except json.JSONDecodeError as exc:
        raise ModelFileError(f"{path}: not valid JSON: line {exc.lineno} column {exc.colno}: {exc.msg}") from None
    except PolicyError as exc:
        raise ModelFileError(f"{path}: {exc}") from None
