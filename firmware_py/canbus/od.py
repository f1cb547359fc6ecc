"""Object dictionary lookups both sides share: the master reading its DCFs, the emulated
nodes checking a download."""

from __future__ import annotations

from canopen.objectdictionary import ObjectDictionary, ODVariable


def variable(od: ObjectDictionary, index: int, subindex: int) -> ODVariable | None:
    """The dictionary's object at ``index:subindex``; None where there is none."""
    try:
        return od.get_variable(index, subindex)
    except (KeyError, TypeError):
        return None
