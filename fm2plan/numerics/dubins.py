"""Dubins paths: the shortest planar curve between two poses with a bounded curvature.

A vehicle that flies forward at a bounded turn radius ``R`` (a fixed-wing) joins a pose
``(x0, y0, θ0)`` to ``(x1, y1, θ1)`` at least cost along one of six words of arcs (``L`` left,
``R`` right, radius ``R``) and a straight ``S``: LSL, RSR, LSR, RSL, RLR, LRL (Dubins 1957). The
closed forms of each word's three lengths are those of Shkel & Lumelsky (2001), in the frame
where the start lies at the origin and the goal on the x axis, lengths in units of ``R``.

This module imports numpy only.

References
----------
.. [1] L. E. Dubins, "On curves of minimal length with a constraint on average curvature, and with
   prescribed initial and terminal positions and tangents", Amer. J. Math. 79(3), 1957.
.. [2] A. M. Shkel, V. Lumelsky, "Classification of the Dubins set", Robotics and Autonomous
   Systems 34(4), 2001.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["shortest", "words", "sample"]

_TWO_PI = 2.0 * math.pi


def _mod(a: float) -> float:
    return a - _TWO_PI * math.floor(a / _TWO_PI)


def _words(a: float, b: float, d: float):
    """(word, t, p, q) of every admissible word, lengths in units of the radius."""
    sa, ca, sb, cb = math.sin(a), math.cos(a), math.sin(b), math.cos(b)
    cab = math.cos(a - b)
    out = []
    p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sa - sb)  # LSL
    if p2 >= 0.0:
        th = math.atan2(cb - ca, d + sa - sb)
        out.append(("LSL", _mod(th - a), math.sqrt(p2), _mod(b - th)))
    p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sb - sa)  # RSR
    if p2 >= 0.0:
        th = math.atan2(ca - cb, d - sa + sb)
        out.append(("RSR", _mod(a - th), math.sqrt(p2), _mod(th - b)))
    p2 = -2.0 + d * d + 2.0 * cab + 2.0 * d * (sa + sb)  # LSR
    if p2 >= 0.0:
        p = math.sqrt(p2)
        th = math.atan2(-ca - cb, d + sa + sb) - math.atan2(-2.0, p)
        out.append(("LSR", _mod(th - a), p, _mod(th - _mod(b))))
    p2 = d * d - 2.0 + 2.0 * cab - 2.0 * d * (sa + sb)  # RSL
    if p2 >= 0.0:
        p = math.sqrt(p2)
        th = math.atan2(ca + cb, d - sa - sb) - math.atan2(2.0, p)
        out.append(("RSL", _mod(a - th), p, _mod(b - th)))
    c = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sa - sb)) / 8.0  # RLR
    if abs(c) <= 1.0:
        p = _mod(_TWO_PI - math.acos(c))
        t = _mod(a - math.atan2(ca - cb, d - sa + sb) + 0.5 * p)
        out.append(("RLR", t, p, _mod(a - b - t + p)))
    c = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sb - sa)) / 8.0  # LRL
    if abs(c) <= 1.0:
        p = _mod(_TWO_PI - math.acos(c))
        t = _mod(-a - math.atan2(ca - cb, d + sa - sb) + 0.5 * p)
        out.append(("LRL", t, p, _mod(b - a - t + p)))
    return out


def shortest(start, goal, radius: float) -> tuple[str, tuple[float, float, float]]:
    """The shortest Dubins word from ``start`` to ``goal``.

    Parameters
    ----------
    start, goal : (x, y, heading) with heading in radians counter-clockwise from +x, metres
    radius : float, metres, > 0

    Returns
    -------
    word : str
        ``"LSL"``, ``"RSR"``, ``"LSR"``, ``"RSL"``, ``"RLR"`` or ``"LRL"``.
    lengths : (float, float, float)
        Lengths of its three pieces, metres.
    """
    return words(start, goal, radius)[0]


def words(start, goal, radius: float) -> list[tuple[str, tuple[float, float, float]]]:
    """Every admissible Dubins word from ``start`` to ``goal``, shortest first (ties in the
    order LSL, RSR, LSR, RSL, RLR, LRL), as :func:`shortest` gives the first: the others are
    the ways round when the shortest one crosses ground the vehicle may not fly over."""
    x0, y0, h0 = (float(v) for v in start)
    x1, y1, h1 = (float(v) for v in goal)
    if not radius > 0:
        raise ValueError("radius must be > 0")
    dx, dy = x1 - x0, y1 - y0
    d = math.hypot(dx, dy) / radius
    phi = math.atan2(dy, dx) if d > 0 else 0.0
    out = _words(_mod(h0 - phi), _mod(h1 - phi), d)
    order = sorted(range(len(out)), key=lambda k: (out[k][1] + out[k][2] + out[k][3], k))
    return [(out[k][0], (out[k][1] * radius, out[k][2] * radius, out[k][3] * radius)) for k in order]


def sample(start, word: str, lengths, radius: float, step: float) -> np.ndarray:
    """Points every ``step`` metres (both ends included) along a Dubins word, shape (n, 3):
    x, y and heading (radians)."""
    x, y, h = (float(v) for v in start)
    total = float(sum(lengths))
    n = max(1, int(math.ceil(total / step)))
    s = np.linspace(0.0, total, n + 1)
    out = np.empty((n + 1, 3))
    ends = np.cumsum(lengths)
    starts = ends - np.asarray(lengths)
    poses = []
    for kind, length in zip(word, lengths):  # the pose at the start of each piece
        poses.append((x, y, h))
        x, y, h = _advance(x, y, h, kind, length, radius)
    for k, sk in enumerate(s):
        i = min(int(np.searchsorted(ends, sk, side="right")), 2)
        px, py, ph = poses[i]
        out[k] = _advance(px, py, ph, word[i], sk - starts[i], radius)
    return out


def _advance(x: float, y: float, h: float, kind: str, length: float, radius: float):
    if kind == "S":
        return x + length * math.cos(h), y + length * math.sin(h), h
    sign = 1.0 if kind == "L" else -1.0
    dh = sign * length / radius
    return (
        x + sign * radius * (math.sin(h + dh) - math.sin(h)),
        y - sign * radius * (math.cos(h + dh) - math.cos(h)),
        h + dh,
    )
