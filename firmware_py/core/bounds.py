"""Saturation, for the 1 kHz path.

``max(low, min(high, value))`` is the plain way to write it, but CPython 3.11 parses the
arguments of ``min`` and ``max`` as a tuple and keywords on every call: the pair costs about
150 ns here, and the control loop and the emulators saturate some twenty values a
millisecond. ``clamp`` gives the same result for every input, NaN included, in a fifth of the
time.
"""

from __future__ import annotations


def clamp(value: float, low: float, high: float) -> float:
    """``max(low, min(high, value))``: ``high`` for a NaN, as that expression gives."""
    capped = value if value < high else high  # min(high, value): high unless value is below
    return capped if capped > low else low  # max(low, capped): low unless capped is above
