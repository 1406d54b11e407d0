"""Strict JSON for everything tradespace prints or writes: a value that does not exist is null.

Python's ``json`` writes NaN and Infinity by default, which strict parsers (JavaScript's
``JSON.parse``, jq, most other languages) reject. A cost that was never computed, a ratio with no
denominator, a loss before its first evaluation: each becomes ``null``. numpy scalars and arrays
become plain numbers and lists.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np


def plain(obj: Any) -> Any:
    """``obj`` with numpy values made Python and non-finite floats made None (recursively)."""
    if isinstance(obj, dict):
        return {k: plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return plain(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def dumps(obj: Any, **kw) -> str:
    """Strict JSON text of ``obj`` (see :func:`plain`); ``kw`` as for :func:`json.dumps`."""
    return json.dumps(plain(obj), allow_nan=False, **kw)
