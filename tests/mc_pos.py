"""An independent Monte-Carlo evaluation of a run's probability of success (shares no planner code).

Targets are drawn from the mission's probability INPUT as the user gave it (the raster's pixels,
the Gaussians, the sample points: the whole distribution, not the planner's grid or zones), with
``numpy.random.default_rng(seed)``, and projected into the run's planning CRS (``report.json``
``crs``) with rasterio's transform. Detection reads only the UAV CSV files: a target is found
the first instant an airborne segment between two consecutive rows passes within half the
swath width of it (definite range, the ``swath`` sensor: the lane spacing or the field-of-view
footprint at the flight height). Airborne: rows whose ``phase`` is not ``ground`` (every row
without a phase column), a segment when both its rows are.

Only yaml, numpy, scipy and rasterio are used: nothing of ``fm2plan``.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import yaml


def _crs_transform(src: str, dst: str, x, y):
    from rasterio.warp import transform

    xs, ys = transform(src, dst, np.ravel(x).tolist(), np.ravel(y).tolist())
    return np.asarray(xs), np.asarray(ys)


def draw_targets(mission_path: Path, n: int, crs: str, seed: int = 0) -> np.ndarray:
    """``n`` targets from the mission's probability input, metric ``(n, 2)`` in ``crs``."""
    import rasterio

    rng = np.random.default_rng(seed)
    m = yaml.safe_load(Path(mission_path).read_text())
    base = Path(mission_path).parent
    prob = m["probability"]
    if "raster" in prob:
        with rasterio.open(base / prob["raster"]) as src:
            a = src.read(1, masked=True).astype(float).filled(0.0)
            a[~np.isfinite(a)] = 0.0
            a = np.maximum(a, 0.0)
            w = a.ravel() / a.sum()
            k = rng.choice(len(w), size=n, p=w)
            row, col = np.divmod(k, a.shape[1])
            fx = col + rng.random(n)
            fy = row + rng.random(n)
            T = src.transform
            x = T.c + T.a * fx + T.b * fy
            y = T.f + T.d * fx + T.e * fy
            return np.column_stack(_crs_transform(src.crs.to_string(), crs, x, y))
    if "gaussians" in prob:
        g = prob["gaussians"]
        comps = g["components"]
        wts = np.array([float(c.get("weight", 1.0)) for c in comps])
        which = rng.choice(len(comps), size=n, p=wts / wts.sum())
        out = np.empty((n, 2))
        for i, c in enumerate(comps):
            sel = which == i
            mx, my = _crs_transform(g.get("crs", "EPSG:4326"), crs, [c["mean"][0]], [c["mean"][1]])
            s1, s2 = c["sigma_m"]
            th = math.radians(float(c.get("angle_deg", 0.0)))
            u = rng.standard_normal((int(sel.sum()), 2)) * [s1, s2]
            rot = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
            out[sel] = np.array([mx[0], my[0]]) + u @ rot.T
        return out
    with open(base / prob["samples"], newline="") as f:
        rows = list(csv.DictReader(f))
    keys = rows[0].keys()
    wts = (
        np.array([float(r.get("weight", 1.0) or 1.0) for r in rows])
        if "weight" in keys
        else np.ones(len(rows))
    )
    k = rng.choice(len(rows), size=n, p=wts / wts.sum())
    if "lon" in keys:
        x = np.array([float(rows[i]["lon"]) for i in k])
        y = np.array([float(rows[i]["lat"]) for i in k])
        return np.column_stack(_crs_transform("EPSG:4326", crs, x, y))
    x = np.array([float(rows[i]["x"]) for i in k])
    y = np.array([float(rows[i]["y"]) for i in k])
    return np.column_stack(_crs_transform(prob.get("crs", "EPSG:4326"), crs, x, y))


def swath_width_m(mission_path: Path) -> float:
    """The swath of the mission's sensor: ``coverage.lane_spacing_m`` (default 150) or the footprint."""
    m = yaml.safe_load(Path(mission_path).read_text())
    cov = m.get("coverage") or {}
    if "sensor" in cov:
        h = float((m.get("flight") or {}).get("height_agl_m", 60.0))
        s = cov["sensor"]
        return 2 * h * math.tan(math.radians(float(s["fov_deg"])) / 2) * (1 - float(s.get("overlap", 0.2)))
    return float(cov.get("lane_spacing_m", cov.get("spacing_m", 150.0)))


def read_rows(csv_path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``t`` (s), ``xy`` (metres, planning CRS) and the airborne flag of each row of a UAV CSV."""
    with open(csv_path, newline="") as f:
        rows = list(csv.DictReader(f))
    t = np.array([float(r["t_s"]) for r in rows])
    xy = np.array([[float(r["x_m"]), float(r["y_m"])] for r in rows])
    air = np.array([r.get("phase", "survey") != "ground" for r in rows])
    return t, xy, air


def detection_times(targets: np.ndarray, outdir: Path, width_m: float) -> np.ndarray:
    """Earliest time each target comes within ``width_m / 2`` of an airborne segment (inf: never)."""
    from scipy.spatial import cKDTree

    r = 0.5 * width_m
    tree = cKDTree(targets)
    first = np.full(len(targets), np.inf)
    for path in sorted(Path(outdir).glob("*.csv")):
        t, xy, air = read_rows(path)
        for i in range(len(t) - 1):
            if not (air[i] and air[i + 1]):
                continue
            a, b = xy[i], xy[i + 1]
            L = float(np.hypot(*(b - a)))
            mid = 0.5 * (a + b)
            cand = tree.query_ball_point(mid, 0.5 * L + r)
            if not cand:
                continue
            q = targets[cand]
            if L > 0:
                u = np.clip(((q - a) @ (b - a)) / (L * L), 0.0, 1.0)
            else:
                u = np.zeros(len(q))
            foot = a + u[:, None] * (b - a)
            d = np.hypot(*(q - foot).T)
            hit = d <= r
            if not hit.any():
                continue
            # the first instant within reach: the entry point of the disc along the segment
            if L > 0:
                along = u * L - np.sqrt(np.maximum(r * r - d * d, 0.0))
                t_enter = t[i] + (t[i + 1] - t[i]) * np.clip(along / L, 0.0, 1.0)
            else:
                t_enter = np.full(len(q), t[i])
            idx = np.asarray(cand)[hit]
            first[idx] = np.minimum(first[idx], t_enter[hit])
    return first


def found_by_end(targets: np.ndarray, outdir: Path, width_m: float) -> np.ndarray:
    """Whether each target comes within ``width_m / 2`` of an airborne segment by the end: the
    segments densified every ``width_m / 40`` and one KD-tree query (the distance to the
    densified points is within ``width_m / 6400`` of the distance to the segments)."""
    from scipy.spatial import cKDTree

    r = 0.5 * width_m
    step = width_m / 40.0
    pts = []
    for path in sorted(Path(outdir).glob("*.csv")):
        _, xy, air = read_rows(path)
        a, b = xy[:-1], xy[1:]
        ok = air[:-1] & air[1:]
        a, b = a[ok], b[ok]
        n = np.maximum(1, np.ceil(np.hypot(*(b - a).T) / step)).astype(int)
        seg = np.repeat(np.arange(len(a)), n + 1)
        start = np.repeat(np.cumsum(n + 1) - (n + 1), n + 1)
        f = (np.arange(len(seg)) - start) / np.repeat(n, n + 1)
        pts.append(a[seg] + f[:, None] * (b[seg] - a[seg]))
    allp = np.vstack(pts) if pts else np.zeros((0, 2))
    if not len(allp):
        return np.zeros(len(targets), bool)
    d, _ = cKDTree(allp).query(targets, k=1, distance_upper_bound=r * (1 + 1e-9))
    return np.isfinite(d)


def evaluate(mission_path: Path, outdir: Path, n: int = 20000, seed: int = 0, *, times: bool = True) -> dict:
    """Final POS from fresh targets (``times``: also each target's detection time, exact but
    slow on long plans; else the final POS only, by :func:`found_by_end`)."""
    rep = json.loads((Path(outdir) / "report.json").read_text())
    targets = draw_targets(mission_path, n, rep["crs"], seed)
    w = swath_width_m(mission_path)
    if times:
        first = detection_times(targets, outdir, w)
        found = np.isfinite(first)
    else:
        found = found_by_end(targets, outdir, w)
        first = np.where(found, 0.0, np.inf)
    end = max(read_rows(p)[0][-1] for p in Path(outdir).glob("*.csv"))
    return {
        "pos": float(found.mean()),
        "first": first,
        "end_s": float(end),
        "stderr": float(math.sqrt(max(found.mean() * (1 - found.mean()), 1e-12) / n)),
    }
