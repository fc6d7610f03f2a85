"""The tabular algorithms by name, gathered from the algorithm files themselves.

Each algorithm file (``q_learning.py``, ``td_prediction.py``, ...) ends with ``SPECS``, the
:class:`~bellmanrl.tabular.spec.AlgorithmSpec` of each name it offers; this module only lists
the files, in the order listings show them. Adding an algorithm: its file with its ``SPECS``,
its update rule in ``updates.py``, its compiled twin in ``kernels.py``, one line here.
"""

from __future__ import annotations

import difflib

from bellmanrl.deprecation import renamed_attributes
from bellmanrl.errors import UnknownAlgorithmError
from bellmanrl.tabular import (
    double_q,
    dyna,
    expected_sarsa,
    mc_control,
    mc_exploring_starts,
    mc_prediction,
    n_step,
    off_policy_mc,
    prioritized_sweeping,
    q_learning,
    sarsa,
    sarsa_lambda,
    td0,
    td_prediction,
)
from bellmanrl.tabular.spec import AlgorithmSpec

#: The algorithm files, in the order listings show their algorithms.
MODULES = (mc_prediction, td0, mc_control, sarsa, q_learning, expected_sarsa, double_q, n_step, sarsa_lambda,
           mc_exploring_starts, off_policy_mc, td_prediction, dyna, prioritized_sweeping)

#: Every tabular algorithm's :class:`AlgorithmSpec` by name (the deep registry's
#: ``ALGORITHMS`` maps names to modules: hence the different name).
ALGORITHM_SPECS: dict[str, AlgorithmSpec] = {spec.name: spec for module in MODULES for spec in module.SPECS}

_ALIASES = {alias: spec.name for spec in ALGORITHM_SPECS.values() for alias in spec.aliases}


def algorithm_spec(name: str) -> AlgorithmSpec:
    """The spec of an algorithm by name (case-insensitive, ``_`` or ``-``), else UnknownAlgorithmError."""
    key = str(name).strip().lower().replace("_", "-")
    key = _ALIASES.get(key, key)
    if key in ALGORITHM_SPECS:
        return ALGORITHM_SPECS[key]
    close = difflib.get_close_matches(key, list(ALGORITHM_SPECS), n=3)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    raise UnknownAlgorithmError(f"unknown tabular algorithm {name!r}{hint} (known: {', '.join(ALGORITHM_SPECS)})")


#: The former names (``ALGORITHMS``, ``get_algorithm``), for one release.
__getattr__ = renamed_attributes({"ALGORITHMS": "ALGORITHM_SPECS", "get_algorithm": "algorithm_spec"}, globals(), __name__)

__all__ = ["ALGORITHM_SPECS", "AlgorithmSpec", "MODULES", "algorithm_spec"]
