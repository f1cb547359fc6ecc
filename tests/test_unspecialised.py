"""``tools/unspecialised.py``: it tells an instruction CPython 3.11 could not specialise from
one it did and from one never reached (the runs it inspects are by hand)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from typing import NamedTuple

import pytest

TOOL = Path(__file__).resolve().parents[1] / "tools" / "unspecialised.py"
spec = importlib.util.spec_from_file_location("unspecialised", TOOL)
unspecialised = importlib.util.module_from_spec(spec)
spec.loader.exec_module(unspecialised)

pytestmark = pytest.mark.skipif(
    sys.version_info[:2] != (3, 11), reason="reads CPython 3.11's quickened bytecode"
)


class Pair(NamedTuple):
    left: float
    right: float


class Slotted:
    __slots__ = ("left", "right")

    def __init__(self, left: float, right: float) -> None:
        self.left, self.right = left, right


def _left(value, never: bool):
    if never:
        return value.right  # never reached: not reported, whatever it holds
    return value.left


def _fresh(function):
    """A copy with a code object of its own: its instructions quicken afresh."""
    code = function.__code__.replace()
    return type(function)(code, function.__globals__, function.__name__)


def test_a_namedtuple_field_is_reported_a_slot_and_an_unreached_line_are_not():
    on_tuple, on_slots = _fresh(_left), _fresh(_left)
    for _ in range(200):  # past the warm-up, and past a failed try's back-off
        on_tuple(Pair(1.0, 2.0), False)
        on_slots(Slotted(1.0, 2.0), False)
    reported = unspecialised.given_up(on_tuple.__code__)
    assert any("LOAD_ATTR_ADAPTIVE left" in line for line in reported), reported
    assert not any("right" in line for line in reported), reported
    assert not any("left" in line for line in unspecialised.given_up(on_slots.__code__))
