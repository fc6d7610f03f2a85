"""Progress of long work: a tqdm bar on a terminal, a status line every few seconds elsewhere.

Every long command (``train``, ``learn``, ``tune``, ``compare``, ``maintenance compare``,
``solve``) reports through one :class:`Progress`. On a terminal it draws a tqdm bar; when
stderr is not a terminal (CI logs, notebooks, ``nohup``, a pipe) a bar would be an unreadable
stream of carriage returns, so it writes one plain line every ``interval`` seconds instead::

    train ppo CartPole-v1: 12,288/50,000 steps (24.6%) | 2,341 steps/s | episodes 61 | return 48.2 | 5 s, ~16 s left

The interval defaults to :data:`DEFAULT_INTERVAL` seconds and is read from the environment
variable ``BELLMANRL_PROGRESS_INTERVAL`` (``0`` writes a line at every update: tests use it).
``quiet=True`` silences everything. Work that finishes within the interval writes no line at
all, so small runs stay silent; work that outlasts it ends with a final line marked ``done``
(work that fails ends without one).

Cost: :meth:`Progress.update` reads the clock and returns when nothing is due, well under a
microsecond, so callers may call it once per loop iteration of Python code. Compiled kernels
that run a whole job in one call (the tabular fast path, a large linear solve) are covered by
``heartbeat=True``: a daemon thread that writes the status (elapsed time, and whatever the last
update said) every interval while the caller is busy; it sleeps in between and costs nothing.

This module sits below every family (it imports only the standard library, and tqdm on a
terminal), so planning, tabular, deep, experiments and maintenance code can all take a
``Progress`` or a callback that feeds one.
"""

from __future__ import annotations

import math
import os
import sys
import threading
import time
from typing import IO, Any

from bellmanrl.errors import ConfigError

#: Seconds between status lines when stderr is not a terminal (and ``BELLMANRL_PROGRESS_INTERVAL`` is unset).
DEFAULT_INTERVAL = 10.0
#: The environment variable that sets the interval in seconds.
INTERVAL_ENV = "BELLMANRL_PROGRESS_INTERVAL"
#: tqdm's format while the count is not known yet (one long call watched by the heartbeat).
_RUNNING_BAR = "{desc}: running, {elapsed}{postfix}"
#: Shortest wait of the heartbeat thread, so an interval of 0 does not spin.
_MIN_HEARTBEAT = 0.5


def progress_interval() -> float:
    """Seconds between status lines: ``BELLMANRL_PROGRESS_INTERVAL`` or :data:`DEFAULT_INTERVAL`.

    Raises
    ------
    ConfigError
        The variable is set to something that is not a non-negative number.
    """
    text = os.environ.get(INTERVAL_ENV)
    if text is None or not text.strip():
        return DEFAULT_INTERVAL
    try:
        value = float(text)
    except ValueError:
        raise ConfigError(f"{INTERVAL_ENV} must be a number of seconds, got {text!r}") from None
    if not (value >= 0.0 and math.isfinite(value)):
        raise ConfigError(f"{INTERVAL_ENV} must be a non-negative number of seconds, got {text!r}")
    return value


def _number(x: Any) -> str:
    """A field value as people read it: thousands separators for counts, 4 significant digits otherwise."""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return str(x)
    if isinstance(x, int) or (float(x).is_integer() and abs(x) >= 1000):
        return f"{int(x):,}"
    if not math.isfinite(x):
        return str(x)
    return f"{x:.4g}"


def _duration(seconds: float) -> str:
    seconds = max(0.0, float(seconds))
    if seconds < 60:
        return f"{seconds:.0f} s"
    if seconds < 3600:
        return f"{int(seconds // 60)} min {int(seconds % 60):02d} s"
    return f"{int(seconds // 3600)} h {int(seconds % 3600 // 60):02d} min"


class Progress:
    """One progress reporter: a tqdm bar on a terminal, periodic status lines otherwise.

    Parameters
    ----------
    desc
        What is running, the start of every line (``"train ppo CartPole-v1"``).
    total
        Units of work in all (``None``: unknown, no percentage or estimate of the time left).
    unit
        Name of one unit (``"step"``, ``"trial"``, ``"seed"``, ``"iteration"``).
    initial
        Units already done (a resumed run), not counted in the rate; ``None``: the count is not
        known until the first :meth:`update` (one long call watched by the heartbeat).
    quiet
        Write nothing.
    interval
        Seconds between lines off a terminal (default :func:`progress_interval`).
    stream
        Where to write (default ``sys.stderr``).
    tty
        Draw a tqdm bar (default: ``stream.isatty()``).
    heartbeat
        Also write the status from a background thread while the caller is busy in one long call.
    rate
        Show units per second (off for work whose units are few and uneven, such as trials).
    delay
        Seconds before a terminal bar appears, so quick work leaves no bar behind.
    """

    def __init__(self, desc: str, total: int | None = None, unit: str = "step", *, initial: int | None = 0,
                 quiet: bool = False, interval: float | None = None, stream: IO[str] | None = None,
                 tty: bool | None = None, heartbeat: bool = False, rate: bool = True, delay: float = 0.0):
        self.desc = desc
        self.total = None if total is None else int(total)
        self.unit = unit
        self.quiet = bool(quiet)
        self.n = None if initial is None else int(initial)
        self.fields: dict[str, Any] = {}
        self.lines_written = 0
        self._initial = 0 if initial is None else int(initial)
        self._rate = bool(rate)
        self._stream = stream if stream is not None else sys.stderr
        self._interval = float(interval) if interval is not None else (0.0 if self.quiet else progress_interval())
        self._t0 = time.perf_counter()
        self._next = self._t0 + self._interval
        self._lock = threading.Lock()
        self._bar = None
        self._closed = False
        self._stop = threading.Event()
        self._thread = None
        if self.quiet:
            return
        if tty is None:
            isatty = getattr(self._stream, "isatty", None)
            tty = bool(isatty()) if isatty is not None else False
        if tty:
            from tqdm import tqdm

            self._bar = tqdm(total=self.total, initial=self.n or 0, desc=desc, unit=unit, file=self._stream,
                             dynamic_ncols=True, leave=True, mininterval=0.5, delay=float(delay),
                             bar_format=_RUNNING_BAR if self.n is None else None)
            self._next = self._t0 + 0.5
        if heartbeat:
            self._thread = threading.Thread(target=self._beat, name="bellmanrl-progress", daemon=True)
            self._thread.start()

    # ------------------------------------------------------------------ feeding it

    def due(self) -> bool:
        """True when an update now would write (lets callers skip computing costly fields)."""
        return not self.quiet and time.perf_counter() >= self._next

    def update(self, n: int | None = None, **fields: Any) -> None:
        """Record ``n`` units done so far (absolute, not an increment) and status fields; write if due."""
        if self.quiet:
            return
        if n is not None:
            self.n = int(n)
        if fields:
            if self._thread is not None:
                with self._lock:  # the heartbeat thread may be reading them
                    self.fields.update(fields)
            else:
                self.fields.update(fields)
        now = time.perf_counter()
        if now >= self._next:
            self._write(now)

    def note(self, line: str) -> None:
        """Write an event line (a finished trial, a row of a table) now, above the bar on a terminal."""
        if self.quiet:
            return
        with self._lock:
            if self._bar is not None:
                self._bar.write(line, file=self._stream)
            else:
                print(line, file=self._stream, flush=True)

    def close(self, n: int | None = None, **fields: Any) -> None:
        """Finish: the final status (a line when the work outlasted the interval), close the bar."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        if self.quiet:
            return
        if n is not None:
            self.n = int(n)
        self.fields.update(fields)
        with self._lock:
            if self._bar is not None:
                self._refresh_bar()
                self._bar.close()
            elif self.lines_written or self.elapsed >= self._interval:
                self._line(time.perf_counter(), final=True)

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, exc_type, *exc) -> None:
        if exc_type is None:
            self.close()
            return
        # the work failed: stop reporting, without a last line that would read as success
        self._closed = True
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        if self._bar is not None:
            with self._lock:
                self._bar.close()

    # ------------------------------------------------------------------ writing

    @property
    def elapsed(self) -> float:
        """Seconds since the reporter was made."""
        return time.perf_counter() - self._t0

    def status(self, now: float | None = None, final: bool = False) -> str:
        """The one-line status as it would be written now."""
        now = time.perf_counter() if now is None else now
        elapsed = now - self._t0
        parts = []
        units = f"{self.unit}s"
        n = self.n
        if n is None:
            parts.append("running")
        elif self.total is not None:
            pct = 100.0 * n / self.total if self.total else 100.0
            parts.append(f"{n:,}/{self.total:,} {units} ({pct:.1f}%)")
        else:
            parts.append(f"{n:,} {self.unit if n == 1 else units}")
        speed = (n - self._initial) / elapsed if n is not None and elapsed > 0 else 0.0
        if self._rate and n is not None and n > self._initial:
            parts.append(f"{speed:,.0f} {units}/s" if speed >= 10 else f"{speed:.3g} {units}/s")
        parts += [f"{k.replace('_', ' ')} {_number(v)}" for k, v in self.fields.items()]
        clock = _duration(elapsed)
        if final:
            clock += ", done"
        elif self.total is not None and speed > 0 and n < self.total:
            clock += f", ~{_duration((self.total - n) / speed)} left"
        parts.append(clock)
        return f"{self.desc}: " + " | ".join(parts)

    def _write(self, now: float) -> None:
        with self._lock:
            if self._closed:
                return
            if self._bar is not None:
                self._refresh_bar()
                self._next = now + 0.5
            else:
                self._line(now)
                self._next = now + self._interval

    def _line(self, now: float, final: bool = False) -> None:
        print(self.status(now, final), file=self._stream, flush=True)
        self.lines_written += 1

    def _refresh_bar(self) -> None:
        if self.n is not None:
            self._bar.n = self.n
            if self._bar.bar_format == _RUNNING_BAR:
                self._bar.bar_format = None  # the count is known now: tqdm's usual bar
        if self.fields:
            self._bar.set_postfix({k: _number(v) for k, v in self.fields.items()}, refresh=False)
        self._bar.refresh()

    def _beat(self) -> None:
        wait = max(self._interval, _MIN_HEARTBEAT) if self._bar is None else 0.5
        while not self._stop.wait(wait):
            if self.total is not None and self.n is not None and self.n >= self.total:
                continue  # all counted; the rest (writing results) ends with close()
            if time.perf_counter() >= self._next:
                self._write(time.perf_counter())
