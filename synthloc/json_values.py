"""Predicates on parsed JSON values, shared by every reader of JSON files (COCO files, results
lists, stereo detections and ground files): JSON ``true`` is not an id, and NaN would pass every
range check.
"""

from __future__ import annotations

import math
from typing import Any


def is_int(value: Any) -> bool:
    """An integer that is not a bool (JSON true is not an id)."""
    return isinstance(value, int) and not isinstance(value, bool)


def is_number(value: Any) -> bool:
    """A finite int or float that is not a bool (NaN would pass every range check)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
