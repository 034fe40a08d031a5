"""Benchmark figures as rows: each figure, its goal, whether it is met, what it is compared with.

Every ``bench_*.py`` that ``run_all.py`` runs has ``figures(quick=False) -> list[dict]``, each dict
made by :func:`figure`; ``run_all.py`` collects them into one table (:func:`text_table`,
:func:`markdown_table`). A row's keys:

- ``figure``: the name (what, on which case);
- ``value``, ``unit``, ``digits`` (decimals printed; ``None``: chosen from the value);
- ``goal`` (text, ``""`` without one), ``goal_op`` (``"<="`` or ``">="``), ``goal_threshold``,
  ``goal_on`` (``"value"`` or ``"ratio"``: what the threshold is compared with);
- ``met``: ``True``, ``False``, or ``None`` when there is no goal or nothing was measured;
- ``peer``, ``peer_name``: the same figure measured in the same run for what it is compared with
  (scikit-fmm, the serial run, the writer replaced), in ``unit``;
- ``ratio``: how many times faster than the peer (peer / value for seconds, value / peer for a
  rate);
- ``note``: details (ns per cell, errors, the stages a total is made of).
"""

from __future__ import annotations

import math
import operator

OPS = {"<=": operator.le, ">=": operator.ge}
SYMBOLS = {"<=": "≤", ">=": "≥"}


def figure(
    name: str,
    value: float | None,
    unit: str = "",
    *,
    goal: tuple[str, float] | None = None,
    on: str = "value",
    peer: float | None = None,
    peer_name: str = "",
    ratio: float | None = None,
    note: str = "",
    digits: int | None = None,
) -> dict:
    """One benchmark figure as a row of the common table.

    Parameters
    ----------
    name : str
    value : float or None
        The figure, in ``unit``; ``None`` when it could not be measured.
    unit : str
        ``"s"``, ``"MB"``, ``"M rows/s"``, ``"×"``, or ``""`` for a plain number.
    goal : (op, threshold), optional
        ``op`` is ``"<="`` or ``">="``; compared with the value (or the ratio, ``on="ratio"``).
    on : {"value", "ratio"}
    peer, peer_name, ratio : optional
        The same figure for the code compared with, and how many times faster this is.
    note : str
    digits : int, optional
        Decimals to print the value with (default: from its size).
    """
    value = None if value is None else float(value)
    peer = None if peer is None else float(peer)
    ratio = None if ratio is None else float(ratio)
    op, threshold, text, met = None, None, "", None
    if goal is not None:
        op, threshold = goal[0], float(goal[1])
        x = value if on == "value" else ratio
        if x is not None and math.isfinite(x):
            met = bool(OPS[op](x, threshold))
        if on == "ratio":
            text = f"{SYMBOLS[op]} {threshold:g}×"
        else:
            text = f"{SYMBOLS[op]} {threshold:g}{_unit(unit)}"
    return dict(
        figure=name,
        value=value,
        unit=unit,
        digits=digits,
        goal=text,
        goal_op=op,
        goal_threshold=threshold,
        goal_on=on if goal is not None else None,
        met=met,
        peer=peer,
        peer_name=peer_name,
        ratio=ratio,
        note=note,
    )


def _unit(unit: str) -> str:
    return "" if not unit else unit if unit == "×" else " " + unit


def number(v: float | None, digits: int | None = None) -> str:
    """``v`` with ``digits`` decimals, or with three significant digits (thousands separated)."""
    if v is None or not math.isfinite(v):
        return "—"
    if digits is None:
        a = abs(v)
        digits = 0 if a >= 100 else 1 if a >= 10 else 2 if a >= 0.1 or a == 0 else 3
    return f"{v:,.{digits}f}"


def cells(row: dict) -> list[str]:
    """The row's printed cells: figure, measured, goal, met, peer / ratio, notes."""
    measured = (
        number(row["value"], row.get("digits")) + _unit(row["unit"])
        if row["value"] is not None
        else "not measured"
    )
    met = {True: "yes", False: "NO", None: "—"}[row["met"]]
    peer = ""
    if row["peer"] is not None:
        peer = f"{row['peer_name']} {number(row['peer'], row.get('digits'))}{_unit(row['unit'])}"
    if row["ratio"] is not None:
        peer = f"{peer}: {number(row['ratio'])}×" if peer else f"{number(row['ratio'])}×"
    return [row["figure"], measured, row["goal"] or "—", met, peer or "—", row["note"]]


HEADER = ["figure", "measured", "goal", "met", "peer: ratio", "notes"]


def text_table(rows: list[dict]) -> str:
    """The rows as an aligned plain-text table (the notes column last, not padded)."""
    table = [HEADER] + [cells(r) for r in rows]
    widths = [max(len(r[i]) for r in table) for i in range(len(HEADER) - 1)]
    right = {1}
    lines = []
    for k, r in enumerate(table):
        parts = [c.rjust(w) if i in right else c.ljust(w) for i, (c, w) in enumerate(zip(r, widths))]
        lines.append(" | ".join(parts + [r[-1]]).rstrip())
        if k == 0:
            lines.append("-+-".join("-" * w for w in widths) + "-+-" + "-" * 5)
    return "\n".join(lines)


def markdown_table(rows: list[dict]) -> str:
    """The rows as a Markdown table."""
    lines = ["| " + " | ".join(HEADER) + " |", "|---|--:|---|---|---|---|"]
    for r in rows:
        lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells(r)) + " |")
    return "\n".join(lines)
