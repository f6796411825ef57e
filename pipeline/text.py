"""Wording helpers for messages and pages (no numeric code, no I/O)."""
from __future__ import annotations


def plural(n: int, noun: str, plural_form: str | None = None) -> str:
    """``n`` and ``noun`` in the number that fits: ``1 recording``, ``0 recordings``, ``2 pieces``.

    ``plural_form`` overrides the regular plural (``noun + "s"``, or ``+ "es"`` after s, x, ch, sh).
    """
    if n == 1:
        return f"{n} {noun}"
    if plural_form is None:
        plural_form = noun + ("es" if noun.endswith(("s", "x", "ch", "sh")) else "s")
    return f"{n} {plural_form}"
