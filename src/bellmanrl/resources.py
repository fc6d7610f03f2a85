"""How much memory a request may take: estimate first, refuse what cannot fit, never allocate and crash.

A 164-byte model file can say ``states = 1000000000``; a flag can say ``--steps 1e9``. Code
that is about to allocate in proportion to a user's number calls :func:`check_memory` with
its estimate, and gets a one-line :class:`~bellmanrl.errors.ResourceLimitError` naming the
estimate and what is available, instead of a ``MemoryError`` or the kernel's OOM killer.

Available memory is the smallest of: ``MemAvailable`` of ``/proc/meminfo`` (or psutil's
``available`` where psutil is installed), the room left under an address-space limit
(``ulimit -v``, ``RLIMIT_AS``), and ``BELLMANRL_MEMORY_LIMIT`` (bytes, or with a K/M/G/T
suffix) when set.
"""

from __future__ import annotations

import os

from bellmanrl.errors import ResourceLimitError

__all__ = ["available_memory", "check_memory", "format_bytes"]

_UNITS = {"": 1, "K": 2**10, "M": 2**20, "G": 2**30, "T": 2**40}


def format_bytes(n: float) -> str:
    """``n`` bytes for a message: ``'7.5 GiB'``, ``'12 MiB'``, ``'300 B'``."""
    n = float(n)
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1024 or unit == "PiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.3g} {unit}"
        n /= 1024
    return f"{n:.3g} EiB"  # pragma: no cover - unreachable


def _meminfo_available() -> int | None:
    try:
        import psutil  # optional: accurate on every platform

        return int(psutil.virtual_memory().available)
    except Exception:  # not installed, or no support on this platform
        pass
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def _address_space_room() -> int | None:
    try:
        import resource

        soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    except (ImportError, OSError, ValueError):
        return None
    if soft == resource.RLIM_INFINITY:
        return None
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            used = next(int(ln.split()[1]) * 1024 for ln in fh if ln.startswith("VmSize:"))
    except (OSError, StopIteration, ValueError, IndexError):
        used = 0
    return max(soft - used, 0)


def _env_limit() -> int | None:
    text = os.environ.get("BELLMANRL_MEMORY_LIMIT", "").strip().upper().removesuffix("B").removesuffix("I")
    if not text:
        return None
    unit = text[-1] if text[-1] in _UNITS else ""
    try:
        return int(float(text[: len(text) - len(unit)]) * _UNITS[unit])
    except ValueError:
        return None


def available_memory() -> int | None:
    """Bytes this process may still allocate, or ``None`` when nothing can tell."""
    found = [x for x in (_meminfo_available(), _address_space_room(), _env_limit()) if x is not None]
    return min(found) if found else None


def check_memory(nbytes: float, what: str) -> None:
    """Raise :class:`ResourceLimitError` when ``nbytes`` (an estimate) exceeds the available memory.

    ``what`` names the request in the message, e.g. ``"--steps 1000000000 (the distribution
    history)"``. Without any way to tell the available memory, an estimate above 1 PiB is still
    refused: no machine has it.
    """
    avail = available_memory()
    limit = avail if avail is not None else 2**50
    if nbytes > limit:
        have = f"the {format_bytes(avail)} available" if avail is not None else "any machine's memory"
        raise ResourceLimitError(f"{what} needs about {format_bytes(nbytes)} of memory, more than {have}")
