"""Figures of long tracks and large rasters are drawn from fewer points, within a quarter pixel:
``plots.drawn_points`` against the full track (an independent point-to-polyline distance)."""

from __future__ import annotations

import numpy as np

from fm2plan.io import plots

from .checkers import point_polyline_distance


def _lawnmower(n_lanes=40, per_lane=6000, spacing=5000.0, length=400000.0, seed=0):
    rng = np.random.default_rng(seed)
    rows = []
    for k in range(n_lanes):
        y = np.linspace(0.0, length, per_lane)
        if k % 2:
            y = y[::-1]
        x = np.full(per_lane, k * spacing) + rng.normal(0.0, 2.0, per_lane)  # jitter
        z = 500.0 + 30.0 * np.sin(y / 9000.0)
        rows.append(np.column_stack([x, y, z]))
    return np.vstack(rows)


def _chord_deviation(q, keep_idx) -> float:
    """Largest 3D distance of a track's rows from the chord between the kept rows around them."""
    worst = 0.0
    for i, j in zip(keep_idx[:-1], keep_idx[1:]):
        a, b = q[i], q[j]
        p = q[i : j + 1]
        ab = b - a
        L2 = float(ab @ ab)
        t = np.clip((p - a) @ ab / L2, 0.0, 1.0) if L2 > 0 else np.zeros(len(p))
        worst = max(worst, float(np.linalg.norm(p - (a + t[:, None] * ab), axis=1).max()))
    return worst


def test_a_long_track_is_drawn_within_a_quarter_pixel():
    xyz = _lawnmower()
    span = float(np.ptp(xyz[:, :2], axis=0).max())
    drawn = plots.drawn_points(xyz, span)
    assert len(drawn) < len(xyz) // 10  # far fewer points ...
    where = {row.tobytes(): k for k, row in enumerate(xyz)}
    keep = np.array([where[row.tobytes()] for row in drawn])
    assert keep[0] == 0 and keep[-1] == len(xyz) - 1 and np.all(np.diff(keep) > 0)
    flat = xyz.copy()
    flat[:, 2] = 0.0  # ... on the same line to the eye
    assert _chord_deviation(flat, keep) <= span / plots.QUARTER_PIXELS + 1e-6
    # and the drawn line passes near every row (independently of the chords)
    sample = xyz[::997, :2]
    assert point_polyline_distance(sample, drawn[:, :2]).max() <= span / plots.QUARTER_PIXELS


def test_a_3d_track_keeps_its_heights_within_a_quarter_pixel_of_the_box():
    xyz = _lawnmower()
    span = float(np.ptp(xyz[:, :2], axis=0).max())
    scale = span / float(np.ptp(xyz[:, 2]))
    drawn = plots.drawn_points(xyz, span, scale)
    assert len(drawn) < len(xyz) // 10
    where = {row.tobytes(): k for k, row in enumerate(xyz)}
    keep = np.array([where[row.tobytes()] for row in drawn])  # rows of the track, in order
    assert np.all(np.diff(keep) > 0)
    q = xyz.copy()
    q[:, 2] *= scale
    assert _chord_deviation(q, keep) <= span / plots.QUARTER_PIXELS + 1e-6
    # heights count: without them (a map) fewer rows are kept
    assert len(plots.drawn_points(xyz, span)) < len(drawn)


def test_a_short_track_is_drawn_whole():
    xyz = _lawnmower(n_lanes=3, per_lane=1000)
    assert np.array_equal(plots.drawn_points(xyz, 1e5), xyz)
