"""Where work runs: this process, a pool of local worker processes, or Ray tasks.

The same function over the same picklable arguments runs in all three, so a user who
outgrows one machine changes ``--backend local`` to ``--backend ray --ray-address HOST:PORT``
and nothing else.

- ``local`` with ``jobs = 1`` runs in this process (simplest to debug, no start-up cost).
- ``local`` with ``jobs = J > 1`` uses ``J`` worker processes started with ``spawn``: a fresh
  interpreter per worker, so no lock, thread or database connection of the parent is copied
  into a child (``fork`` would copy SQLAlchemy's connection pool and Numba's threads).
- ``ray`` submits each item as a Ray task needing one CPU. With no address a local Ray
  instance is started with ``num_cpus = jobs``, no dashboard and worker logs kept out of the
  terminal (settings that start in a few seconds); with an address, ``ray.init(address=...)``
  joins that cluster. A task lost with its node (a machine of the cluster died) is resubmitted
  to a surviving node; an exception a task raises is a result and is not retried. An instance
  this module started is shut down when the work is done; one that was already running (a test
  fixture, a notebook) is left running.
"""

from __future__ import annotations

import logging
import multiprocessing
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from bellmanrl.errors import ConfigError
from bellmanrl.validation import need

BACKENDS = ("local", "ray")


@dataclass(frozen=True)
class Backend:
    """Where to run and how wide."""

    kind: str = "local"
    """``"local"`` or ``"ray"``."""
    jobs: int = 1
    """Work items in flight at once (local processes, or Ray tasks)."""
    ray_address: str | None = None
    """Ray cluster to join (``"auto"``, ``"HOST:PORT"``, ``"ray://HOST:10001"``); ``None`` starts a local one."""

    def __post_init__(self) -> None:
        need(self.kind in BACKENDS, f"backend must be one of {', '.join(BACKENDS)}, got {self.kind!r}")
        need(isinstance(self.jobs, int) and not isinstance(self.jobs, bool) and self.jobs >= 1,
             f"jobs must be a positive integer, got {self.jobs!r}")
        need(self.ray_address is None or self.kind == "ray", "--ray-address needs --backend ray")

    def describe(self) -> str:
        """One phrase for summaries: ``"local, 2 processes"``, ``"ray (local instance), 2 tasks"``."""
        if self.kind == "local":
            return "local, in-process" if self.jobs == 1 else f"local, {self.jobs} processes"
        where = self.ray_address or "local instance"
        return f"ray ({where}), {self.jobs} tasks in flight"


def spawn_pool(jobs: int) -> ProcessPoolExecutor:
    """A pool of ``jobs`` fresh worker processes (``spawn`` start method)."""
    return ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn"))


@contextmanager
def ray_session(jobs: int, address: str | None = None):
    """Make sure Ray is initialized; shut it down afterwards only if this call started it."""
    try:
        import ray
    except ImportError:
        raise ConfigError("--backend ray needs Ray: pip install 'bellmanrl[distributed]'") from None
    started = False
    if not ray.is_initialized():
        try:
            if address:
                ray.init(address=address, log_to_driver=False, logging_level=logging.WARNING)
            else:
                ray.init(
                    num_cpus=jobs,
                    include_dashboard=False,
                    log_to_driver=False,
                    logging_level=logging.WARNING,
                )
        except ConnectionError as exc:
            raise ConfigError(f"cannot reach the Ray cluster at {address!r}: {exc}") from None
        started = True
    try:
        yield ray
    finally:
        if started:
            ray.shutdown()


#: How often Ray resubmits a task whose worker or node died under it (a killed node, a worker
#: killed for memory). An exception the task itself raises is never retried: it is a result.
RAY_SYSTEM_RETRIES = 3


def ray_remote(ray, func: Callable[..., Any]):
    """``func`` as a Ray remote function needing one CPU.

    A task lost to a system failure (its worker process or its whole node died) is resubmitted,
    up to :data:`RAY_SYSTEM_RETRIES` times, to whichever node is alive: the work items are pure
    functions of their arguments, so a rerun gives the result the lost run would have given.
    An exception raised by the task is not retried (``retry_exceptions=False``): a crashing
    trial or seed is reported as failed, once.
    """
    return ray.remote(num_cpus=1, max_retries=RAY_SYSTEM_RETRIES, retry_exceptions=False)(func)


def map_unordered(
    func: Callable[..., Any], items: Sequence[tuple], backend: Backend
) -> Iterator[tuple[int, Any, BaseException | None]]:
    """Run ``func(*item)`` for every item; yield ``(index, result, error)`` as each finishes.

    An item whose call raises yields ``(index, None, exception)`` and the others go on, so one
    crashing seed does not lose the rest of a comparison.
    """
    if backend.kind == "local" and backend.jobs == 1:
        for i, item in enumerate(items):
            try:
                yield i, func(*item), None
            except Exception as exc:  # noqa: BLE001 - reported per item
                yield i, None, exc
        return
    if backend.kind == "local":
        with spawn_pool(min(backend.jobs, len(items)) or 1) as pool:
            futures = {pool.submit(func, *item): i for i, item in enumerate(items)}
            for fut in _as_completed(futures):
                i = futures[fut]
                exc = fut.exception()
                yield i, (None if exc else fut.result()), exc
        return
    with ray_session(backend.jobs, backend.ray_address) as ray:
        remote = ray_remote(ray, func)
        pending: dict[Any, int] = {}
        queue = list(enumerate(items))
        queue.reverse()
        while queue or pending:
            while queue and len(pending) < backend.jobs:
                i, item = queue.pop()
                pending[remote.remote(*item)] = i
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                i = pending.pop(ref)
                try:
                    yield i, ray.get(ref), None
                except Exception as exc:  # noqa: BLE001 - ray.exceptions.RayTaskError wraps the cause
                    yield i, None, unwrap_ray_error(exc)


def _as_completed(futures):
    pending = set(futures)
    while pending:
        done, pending = wait(pending, return_when=FIRST_COMPLETED)
        yield from done


def unwrap_ray_error(exc: BaseException) -> BaseException:
    """The user's exception inside a ``RayTaskError`` (Ray wraps what a task raised)."""
    cause = getattr(exc, "cause", None)
    return cause if isinstance(cause, BaseException) else exc
