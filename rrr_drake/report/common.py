"""Number formatting shared by the report's sections."""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

#: Decimals to which description values (m, rad, kg, ...) are rounded before display. The
#: presets are generated with trigonometry, which leaves round-off near 1e-17 where the value is
#: zero (cos 90 deg * 0.25 m); a nanometre (or nanoradian) is far below anything a mechanism
#: description means and far above that round-off.
DESCRIPTION_DECIMALS = 9


def fmt(v: float, digits: int = 4) -> str:
    """``v`` to ``digits`` significant digits; ``n/a`` for a value that does not apply (NaN,
    as ``rrr-drake verify`` prints it) or is missing (None, from a JSON result)."""
    if v is None or math.isnan(float(v)):
        return "n/a"
    return f"{float(v):.{digits}g}"


def fmt_desc(v: float, digits: int = 4) -> str:
    """A description value: rounded to :data:`DESCRIPTION_DECIMALS`, then ``digits`` digits."""
    r = round(float(v), DESCRIPTION_DECIMALS)
    return fmt(r + 0.0, digits)  # + 0.0 turns -0.0 into 0.0


def plain(values: Iterable) -> str:
    """A sequence of numbers as ``[1, 0, 2]`` (plain Python numbers, no numpy reprs)."""
    out = []
    for v in values:
        v = v.item() if isinstance(v, np.generic) else v
        out.append(str(v) if isinstance(v, int) else fmt(v))
    return "[" + ", ".join(out) + "]"
