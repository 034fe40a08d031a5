"""What a flown search found: the POD of the tracks actually flown, the posterior, and the gaps.

After the sorties a SAR coordinator debriefs: which cells were searched, how well, and where the
flights left holes. :func:`flown_track` turns a flown log (lon/lat, altitude above the DEM's
datum) into a :class:`~fm2plan.core.model.Track` in the planning frame, its height over the ground
below it taken from the terrain; :func:`debrief` runs the mission's sensor over those tracks with
the same detection passes and line of sight the planner measures its plans with
(:func:`fm2plan.coverage.pod.pass_events`) and gives the POD per cell, the mass found (overall, per
UAV and per zone) and the posterior (Bayes, :func:`fm2plan.coverage.outcome.posterior`);
:func:`gaps` compares the planned rows with the flown POD: the stretches of a planned track whose
cells got less than half the POD the plan expected, said *not flown* when no flown sample came
within half a lane of them, else *not detected* (flown too high, or the view was blocked).

Updates compose: passes combine independently (``1 - POD = Π (1 - p_pass)``), so the posterior
of a posterior is the posterior of the union of the flights.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fm2plan.core.model import GROUND, SURVEY, Track
from fm2plan.errors import InputError

__all__ = [
    "GROUND_AGL_M",
    "Debrief",
    "debrief",
    "flown_track",
    "flown_tracks",
    "gaps",
    "pod_from_posterior",
    "track_share_near",
]

GROUND_AGL_M = 2.0  # a flown sample lower than this over the ground is on the ground (not searching)
GAP_RATIO = 0.5  # a planned cell is a gap when its flown POD is below this share of the planned one
GAP_MIN_POD = 0.2  # ... and the plan expected at least this POD there
GAP_MIN_M = 100.0  # shorter stretches of a planned track are not reported
GAP_S = 30.0  # a log with no fix for longer than this (and 10 median intervals) has a gap there


def flown_tracks(flown, terrain, uav: str) -> list[Track]:
    """A flown log as :class:`Track` pieces on the planning frame, cut where the log has a gap.

    A gap (no fix for longer than :data:`GAP_S` and ten times the log's median interval: a lost
    link, a logger stopped) is not searched: the UAV's path there is not known, and a straight
    chord across it would credit cells nobody saw.
    """
    tr = flown_track(flown, terrain, uav)
    t = np.asarray(tr.t)
    if len(t) < 3:
        return [tr]
    dt = np.diff(t)
    pos = dt[dt > 0]
    limit = max(GAP_S, 10.0 * float(np.median(pos))) if len(pos) else GAP_S
    cuts = np.flatnonzero(dt > limit) + 1
    if not len(cuts):
        return [tr]
    out = []
    for a, b in zip(np.r_[0, cuts], np.r_[cuts, len(t)]):
        sl = slice(int(a), int(b))
        out.append(
            Track(
                uav=uav,
                t=tr.t[sl],
                xyz=tr.xyz[sl],
                agl=tr.agl[sl],
                rel_speed=tr.rel_speed[sl],
                speed_mps=tr.speed_mps[sl],
                vz_mps=tr.vz_mps[sl],
                phase=tr.phase[sl],
            )
        )
    return out


def flown_track(flown, terrain, uav: str) -> Track:
    """A flown log as a :class:`Track` on the planning frame (gaps bridged by a chord; see
    :func:`flown_tracks`).

    Parameters
    ----------
    flown : FlownTrack
        Positions in lon/lat (degrees), altitude above the DEM's datum (metres), times (s).
    terrain : Terrain
        The planning grid's surface: gives the metric frame and the ground under the UAV.
    uav : str
        The plan's UAV the log is matched to.

    Returns
    -------
    Track
        ``xyz`` in the planning CRS; ``agl`` over the surface; samples below
        :data:`GROUND_AGL_M` or off the planning grid (a fix at 0, 0) in the ``ground`` phase
        (they, and the segments that touch them, do not search), the others ``survey``.

    Raises
    ------
    InputError
        No sample lies on the planning grid (a log from another area).
    """
    x, y = terrain.from_lonlat(flown.lon, flown.lat)
    g = terrain.grid
    xmin, ymin, xmax, ymax = g.bounds
    on = (x >= xmin) & (x <= xmax) & (y >= ymin) & (y <= ymax)
    if not on.any():
        lon0, lat0 = float(np.median(flown.lon)), float(np.median(flown.lat))
        glon, glat = terrain.to_lonlat(np.array([xmin, xmax]), np.array([ymin, ymax]))
        raise InputError(
            f"no position of the log lies on the planning grid (the log is around lon {lon0:.5f}, "
            f"lat {lat0:.5f}; the grid spans lon {glon[0]:.5f} to {glon[1]:.5f}, lat {glat[0]:.5f} to "
            f"{glat[1]:.5f}): a log from another area",
            str(flown.path),
        )
    t = np.asarray(flown.t_s, np.float64)
    z = np.asarray(flown.alt_m, np.float64)
    ground = terrain.height_at(x, y)
    agl = z - ground
    phase = np.where(on & (agl >= GROUND_AGL_M), SURVEY, GROUND).astype(np.int8)
    xyz = np.column_stack([x, y, z])
    dt = np.diff(t)
    with np.errstate(divide="ignore", invalid="ignore"):
        v = np.where(dt > 0, np.linalg.norm(np.diff(xyz, axis=0), axis=1) / dt, 0.0)
        vz = np.where(dt > 0, np.diff(z) / dt, 0.0)
    v = np.r_[v, v[-1:]] if len(v) else np.zeros(len(t))
    vz = np.r_[vz, vz[-1:]] if len(vz) else np.zeros(len(t))
    return Track(
        uav=uav,
        t=t,
        xyz=xyz,
        agl=agl,
        rel_speed=np.ones(len(t)),
        speed_mps=v,
        vz_mps=vz,
        phase=phase,
    )


@dataclass(frozen=True)
class Debrief:
    """The flown search on the probability input.

    Parameters
    ----------
    pod : ndarray, shape (nx, ny), float64
        POD per cell of all flown tracks together.
    posterior : ndarray, shape (nx, ny), float64
        ``prob (1 - POD)`` renormalised over all that was not found (the mass beyond the grid
        included): the next search's probability.
    found : float
        The mass found, ``Σ prob POD``: the POS of the flights on the whole input.
    found_per_uav : dict of str to float
        The mass each UAV's tracks alone would have found.
    zones : tuple of dict
        Per zone label: ``label``, ``poa`` (input mass in it), ``pos`` (mass found in it) and
        ``pod`` (``pos / poa``).
    poa_outside_grid : float
    posterior_outside_grid : float
        The share beyond the grid after the update.
    pos_t_s, pos : ndarray, float64
        The flights' POS(t), seconds since their first row.
    """

    pod: np.ndarray
    posterior: np.ndarray
    found: float
    found_per_uav: dict
    zones: tuple[dict, ...]
    poa_outside_grid: float
    posterior_outside_grid: float
    pos_t_s: np.ndarray
    pos: np.ndarray


def debrief(
    tracks: Sequence[Track],
    sensor,
    terrain,
    prob: np.ndarray,
    *,
    poa_outside_grid: float = 0.0,
    zone_labels: np.ndarray | None = None,
    n_times: int = 101,
) -> Debrief:
    """POD, mass found and posterior of flown ``tracks`` on ``prob``.

    Parameters
    ----------
    tracks : sequence of Track
        The flown tracks (:func:`flown_track`).
    sensor : Sensor
        The mission's sensor (:func:`fm2plan.coverage.sensors.sensor_for`).
    terrain : Terrain
        Its surface at the cell centres is the target's height and blocks the view.
    prob : ndarray, shape (nx, ny), float64
        The probability input's mass per cell (sums to ``1 - poa_outside_grid``).
    poa_outside_grid : float
    zone_labels : ndarray, shape (nx, ny), int, optional
        The plan's zones (0 outside).
    n_times : int
        Samples of the POS(t) curve.
    """
    from fm2plan.coverage.outcome import posterior
    from fm2plan.coverage.pod import Passes, pass_events

    prob = np.asarray(prob, np.float64)
    passes = pass_events(tracks, sensor, terrain.grid, terrain.height)
    pod = passes.pod()
    post, found = posterior(prob, pod, poa_outside_grid=poa_outside_grid)
    rest = float((prob * (1.0 - pod)).sum()) + float(poa_outside_grid)
    post_out = float(poa_outside_grid) / rest if rest > 0 else 0.0
    per = {}
    names = np.array([tr.uav for tr in tracks], dtype=object)
    for name in dict.fromkeys(tr.uav for tr in tracks):
        k = np.isin(passes.uav, np.flatnonzero(names == name))
        pu = Passes(passes.shape, passes.cell[k], passes.t[k], passes.p[k], passes.uav[k]).pod()
        per[name] = float((prob * pu).sum())
    zones = []
    if zone_labels is not None:
        lab = np.asarray(zone_labels)
        for z in np.unique(lab[lab > 0]):
            m = lab == z
            poa = float(prob[m].sum())
            got = float((prob[m] * pod[m]).sum())
            zones.append({"label": int(z), "poa": poa, "pos": got, "pod": got / poa if poa > 0 else None})
    live = [tr for tr in tracks if len(tr.t)]
    t0 = min((float(tr.t[0]) for tr in live), default=0.0)
    t1 = max((float(tr.t[-1]) for tr in live), default=0.0)
    ts = np.linspace(t0, t1, max(int(n_times), 2))
    curve = passes.pos_at(prob, ts)
    return Debrief(
        pod=pod,
        posterior=post,
        found=found,
        found_per_uav=per,
        zones=tuple(zones),
        poa_outside_grid=float(poa_outside_grid),
        posterior_outside_grid=post_out,
        pos_t_s=ts,
        pos=curve,
    )


def track_share_near(planned: Track, xy: np.ndarray, radius_m: float) -> float:
    """Share of ``planned``'s airborne length within ``radius_m`` of any of the points ``xy``
    (``(n, 2)`` metres): how much of a planned track a flown log covers.

    Both are thinned to a step of ``radius_m / 8`` along their paths first (a tree of fewer
    points, fewer queries; the radius widened by the step): a share, not a survey."""
    from scipy.spatial import cKDTree

    p = np.asarray(planned.xyz, np.float64)[:, :2]
    if len(p) < 2 or not len(xy):
        return 0.0
    step = 0.125 * float(radius_m)
    on = np.ones(len(p), bool) if planned.phase is None else np.asarray(planned.phase) != GROUND
    seg = np.hypot(*np.diff(p, axis=0).T) * (on[:-1] & on[1:])
    total = float(seg.sum())
    if total <= 0:
        return 0.0
    # the planned airborne length as points every step (each standing for one step of it)
    s = np.r_[0.0, np.cumsum(seg)]
    at = np.arange(0.5 * step, total, step) if total > step else np.array([0.5 * total])
    k = np.clip(np.searchsorted(s, at, side="right") - 1, 0, len(seg) - 1)
    f = np.where(seg[k] > 0, (at - s[k]) / np.where(seg[k] > 0, seg[k], 1.0), 0.0)
    pts = p[k] + f[:, None] * (p[k + 1] - p[k])
    q = np.asarray(xy, np.float64)
    sq = np.r_[0.0, np.cumsum(np.hypot(*np.diff(q, axis=0).T))]
    keep = np.r_[True, np.diff(np.floor(sq / step)) > 0]
    d, _ = cKDTree(q[keep]).query(pts, distance_upper_bound=radius_m + step)
    return float(np.isfinite(d).mean())


def gaps(
    planned: Track,
    pod_flown: np.ndarray,
    pod_planned: np.ndarray,
    grid,
    flown_xy: np.ndarray,
    flown_agl: np.ndarray,
    lane_spacing_m: float,
    *,
    min_length_m: float = GAP_MIN_M,
) -> list[dict]:
    """The stretches of a planned track whose cells the flights searched much less than planned.

    Parameters
    ----------
    planned : Track
        A planned track (the leader's: it flies the lanes).
    pod_flown, pod_planned : ndarray, shape (nx, ny), float64
        POD of the flown tracks and of the planned ones.
    grid : Grid
    flown_xy : ndarray, shape (n, 2), float64, metres
        Every flown airborne sample.
    flown_agl : ndarray, shape (n,), float64, metres
        Their heights over the ground.
    lane_spacing_m : float
        The plan's lane spacing: a flown sample within half of it flew the lane.
    min_length_m : float
        Shorter stretches are not reported.

    Returns
    -------
    list of dict
        Per stretch, in the planned order: ``t_start_s``, ``t_end_s``, ``length_m``,
        ``xy_start``, ``xy_end`` (metres), ``planned_pod`` and ``flown_pod`` (means over its cells),
        ``reason`` (``not flown`` or ``not detected``), when flown ``flown_agl_m`` (the median
        height over the ground of the flown samples within half a lane), and with sorties the
        ``sortie`` it belongs to.

    Notes
    -----
    A planned row is a gap when the plan expected at least :data:`GAP_MIN_POD` in its cell and the
    flights got less than :data:`GAP_RATIO` of it; it is *not detected* when a flown sample came
    within half a lane of it, else *not flown*; consecutive gap rows of one reason form a stretch.
    """
    from scipy.spatial import cKDTree

    p = np.asarray(planned.xyz, np.float64)
    t = np.asarray(planned.t, np.float64)
    if len(p) < 2:
        return []
    on = np.ones(len(p), bool) if planned.phase is None else np.asarray(planned.phase) == SURVEY
    fi, fj = grid.xy_to_ij(p[:, 0], p[:, 1])
    ok = (fi >= -0.5) & (fi <= grid.nx - 0.5) & (fj >= -0.5) & (fj <= grid.ny - 0.5)
    i = np.clip(np.rint(np.where(ok, fi, 0)).astype(np.int64), 0, grid.nx - 1)
    j = np.clip(np.rint(np.where(ok, fj, 0)).astype(np.int64), 0, grid.ny - 1)
    want = pod_planned[i, j]
    got = pod_flown[i, j]
    bad = on & ok & (want >= GAP_MIN_POD) & (got < GAP_RATIO * want)
    if not bad.any():
        return []
    half = 0.5 * float(lane_spacing_m)
    tree = cKDTree(np.asarray(flown_xy, np.float64)) if len(flown_xy) else None
    near = np.zeros(len(p), bool)
    if tree is not None:
        d, _ = tree.query(p[:, :2], distance_upper_bound=half)
        near = np.isfinite(d)
    # 0: fine, 1: not flown, 2: flown over but not detected; a stretch is a run of one code
    code = np.where(bad, np.where(near, 2, 1), 0)
    brk = np.flatnonzero(np.diff(code) != 0) + 1
    seg = np.r_[0.0, np.hypot(*np.diff(p[:, :2], axis=0).T)]
    out = []
    for a, b in zip(np.r_[0, brk], np.r_[brk, len(p)]):
        if code[a] == 0:
            continue
        length = float(seg[a + 1 : b].sum())
        if length < min_length_m:
            continue
        rows = p[a:b, :2]
        g = {
            "t_start_s": float(t[a]),
            "t_end_s": float(t[b - 1]),
            "length_m": length,
            "xy_start": [float(rows[0, 0]), float(rows[0, 1])],
            "xy_end": [float(rows[-1, 0]), float(rows[-1, 1])],
            "planned_pod": float(want[a:b].mean()),
            "flown_pod": float(got[a:b].mean()),
            "reason": "not detected" if code[a] == 2 else "not flown",
        }
        if code[a] == 2:
            hits = tree.query_ball_point(rows, half)
            idx = np.unique(np.concatenate([np.asarray(h, np.int64) for h in hits]))
            g["flown_agl_m"] = float(np.median(np.asarray(flown_agl)[idx]))
        if planned.sortie is not None:
            g["sortie"] = int(np.asarray(planned.sortie)[a])
        out.append(g)
    return out


def pod_from_posterior(prob: np.ndarray, posterior: np.ndarray, found: float) -> np.ndarray:
    """The POD a search had per cell, from its posterior (Bayes backwards).

    ``posterior = prob (1 - POD) / (1 - found)``, so ``POD = 1 - posterior (1 - found) / prob``;
    0 where ``prob`` is under 1e-12 of its maximum (no mass to say anything by, and no search
    finds anything there), clipped to 0..1 (the posterior's float32 rounding).

    Parameters
    ----------
    prob : ndarray, shape (nx, ny), float64
        The probability the search was measured on (cell masses).
    posterior : ndarray, shape (nx, ny)
        Its posterior (cell masses).
    found : float
        The mass the search found.
    """
    prob = np.asarray(prob, np.float64)
    post = np.asarray(posterior, np.float64)
    some = prob > 1e-12 * float(prob.max()) if prob.size else np.zeros(prob.shape, bool)
    pod = np.zeros(prob.shape)
    pod[some] = 1.0 - post[some] * (1.0 - float(found)) / prob[some]
    return np.clip(pod, 0.0, 1.0)
