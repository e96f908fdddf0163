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


def format_pose(x) -> str:
    """A pose or any short vector as people write it: ``(0.5, 0, -0.1)`` (6 significant
    digits, no numpy type names)."""
    return "(" + ", ".join(f"{float(v):.6g}" for v in x) + ")"


def listed(values, *, fmt: str = "{:g}", last: str = ", ") -> str:
    """Numbers as people list them, no brackets: ``0, 0, 0, 0``; with ``last=" and "``,
    ``1.5 and 4.5`` or ``1, 2 and 3``; ``none`` for no values."""
    words = [fmt.format(float(v)) for v in values]
    if not words:
        return "none"
    return words[0] if len(words) == 1 else ", ".join(words[:-1]) + last + words[-1]
