"""What :func:`bellmanrl.tabular.learn` needs to know of an algorithm; each algorithm's file declares its own.

An algorithm file ends with ``SPECS``, a tuple of :class:`AlgorithmSpec` (one per name it
offers); :mod:`bellmanrl.tabular.registry` gathers them into ``ALGORITHM_SPECS``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable


@dataclass(frozen=True)
class AlgorithmSpec:
    """One tabular algorithm: its name, its generic episode, its compiled kernel and what it needs."""

    #: The name ``learn`` and the command line take (lower case, words joined by ``-``).
    name: str
    #: "control" (learns Q and a policy) or "prediction" (learns v_pi of a given policy).
    kind: str
    #: The generic-path episode function, ``episode(run) -> (return, steps)``.
    episode: Callable
    #: The kernel code in :mod:`bellmanrl.tabular.kernels` (its compiled twin).
    code: int
    #: Action-value tables it learns (Double Q: 2; they are averaged for the result).
    tables: int = 1
    #: One line for listings.
    summary: str = ""
    #: What the algorithm needs of an environment: "episodic" (it learns when an episode ends, so
    #: episodes must end: a terminal state or a time limit), "start-state" (resettable to a chosen
    #: state: exploring starts), "deterministic" (its learned model keeps one outcome per pair).
    #: TD methods, which learn every step, need none of these. An exact model is never needed:
    #: it selects the compiled path and gives the exact answer to compare with.
    needs: tuple[str, ...] = ()
    #: Whether a compiled kernel exists (else every run takes the generic path).
    fast: bool = True
    #: Other spellings ``algorithm_spec`` accepts (already lower case, ``-`` for ``_``).
    aliases: tuple[str, ...] = ()
