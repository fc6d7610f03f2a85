"""Plain-Python copies of results for ``json.dumps``: every JSON file and ``--json`` output uses it."""

from __future__ import annotations

from typing import Any

import numpy as np


def to_jsonable(obj: Any) -> Any:
    """Convert NumPy scalars and arrays (recursively) to plain Python for ``json.dumps``.

    Infinite floats become ``+-1e308`` and NaN becomes ``None``, since JSON has neither.
    """
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float) and not np.isfinite(obj):
        return None if np.isnan(obj) else (1e308 if obj > 0 else -1e308)
    return obj
