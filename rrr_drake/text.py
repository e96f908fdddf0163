"""Plain-text helpers for the command output."""

from __future__ import annotations


def counted(n: int, noun: str, plural: str | None = None) -> str:
    """``n`` and the noun in the right number: ``1 design``, ``2 designs``, ``0 designs``.

    Args:
        n: the count.
        noun: the singular.
        plural: the plural where it is not ``noun + "s"`` (``"samples"`` is the default).
    """
    return f"{n} {noun if n == 1 else (plural or noun + 's')}"
