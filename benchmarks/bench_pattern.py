"""What each coverage pattern finds over time: ``paper``, ``pos`` and a straight-lane lawnmower.

For the demo, the sorties demo and the drift-particle sea mission
(:func:`tests.scenarios.drift_mission`, a triangle), the mission is planned in process under
``coverage.pattern: paper`` and ``pos`` and its search evaluated as ``fm2plan run`` does
(:func:`fm2plan.io.outputs.plan_search`: every pass of every UAV over the whole probability
input): the efficiency η = POS / definite-range limit at 25, 50 and 75 % of the plan's duration,
the time to POS 0.5 (t50) and the expected time to detection E[T] = ∫ (1 − POS) dt over the
``pos`` plan's duration (a plan that ends earlier holds its final POS).

Beside them, QGroundControl's survey pattern flown by the same formation for the same time:
parallel straight lanes over the zones' bounding polygon (the convex hull of their cells), one
formation width apart (the ``pos`` formation abreast: N lanes of one UAV's swath, at the
``pos`` lanes' spacing), joined end to end, entered at the lane end nearest the launch point or
``coverage.start``, at the angle of 0..165° in 15° steps with the least E[T]. **A simple model,
not a plan:** the formation is rigid (each UAV at its abreast offset across the local heading),
flies the 2D polyline at the ``pos`` leader's mean ground speed at the planned height over the
DEM (``flight.height_agl_m`` over the surface under each sample), with no smoothing, turns,
separation or airspace checks, and only in the ``pos`` plan's survey windows (with sorties: its
transits, returns and battery swaps are free, to its advantage; the same survey time). Its POS
is the project's own detection evaluation (:func:`fm2plan.coverage.outcome.evaluate_search`) on
those tracks.

The several-team demo (``configs/mount_washington_teams.yaml``: two teams from their own
sites) is planned under both patterns as ``fm2plan run`` plans it (:func:`fm2plan.plan.teams.
plan_teams`) and evaluated on every team's tracks together: η, t50, final POS and E[T], without
the lawnmower (one per sector would fly the teams' split, not QGroundControl's survey).

Over random rugged missions (``tests/mountains.py``: 3-arc-second DEMs, triangles at 60 m under
a 120 m ceiling, two Gaussians), planned under ``pos`` and evaluated the same way: how many meet
the issue's η ≥ 0.6 / 0.8 / 0.8 at 25 / 50 / 75 %, with no launch site (:data:`RUGGED_SEEDS`)
and from a site 2 km away with a 30-minute battery (:data:`SORTIE_SEEDS`); each set under the
generator's ``area.mass`` 0.6 and at the default 0.9. Each miss is given with the ceilings on its
η that no order of the same lanes lifts (:func:`miss_bounds`: transits that find nothing, the
probability within the zones' reach).

Run: ``python benchmarks/bench_pattern.py`` (or through ``run_all.py``).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
from fm2plan.coverage.patterns import detection as _detection  # noqa: E402  (the marks and their goals)

CONFIGS = HERE.parent / "configs"
CASES = ("mount_washington", "mount_washington_sorties", "drift")  # one formation each
TEAMS_CASE = "mount_washington_teams"  # the several-team mission (its η over every team's tracks)
RUGGED_SEEDS = tuple(range(1, 29))  # tests/mountains.py seeds, no launch site
SORTIE_SEEDS = tuple(range(1, 13))  # the same with a site 2 km away and a 30-minute battery
ETA_GOALS = dict(zip(_detection.ETA_MARKS, _detection.ETA_GOALS))  # {0.25: 0.6, 0.5: 0.8, 0.75: 0.8}
DEFAULT_MASS = 0.9  # area.mass's default (fm2plan.mission.schema.AreaConfig)
ANGLES_DEG = tuple(range(0, 180, 15))


def _hm(s):
    return "—" if s is None else f"{int(s // 3600)}:{int(s % 3600 // 60):02d}"


def _mission(name: str, pattern: str):
    """A case of :data:`CASES` (or the teams demo) under ``pattern``: a demo's config, or the
    drift-particle sea mission (``drift``: :func:`tests.scenarios.drift_mission`, a triangle,
    written to a temporary folder that lives as long as the process)."""
    import yaml

    from fm2plan.mission import parse_mission

    if name == "drift":
        import tempfile

        from tests.scenarios import drift_mission

        global _DRIFT_DIR
        if _DRIFT_DIR is None:
            _DRIFT_DIR = tempfile.TemporaryDirectory(prefix="fm2plan-bench-drift-")
        path = drift_mission(Path(_DRIFT_DIR.name), shape="triangle")
    else:
        path = CONFIGS / f"{name}.yaml"
    data = yaml.safe_load(path.read_text())
    data.setdefault("coverage", {})["pattern"] = pattern
    return parse_mission(data, path.parent, path)


_DRIFT_DIR = None


def _expected(outcome, horizon: float) -> float:
    """∫ (1 − POS) dt from the first row over ``horizon`` seconds (the final POS held after)."""
    t = outcome.t_s - outcome.t_s[0]
    tt = np.linspace(0.0, horizon, 2001)
    return float(np.trapezoid(1.0 - np.interp(tt, t, outcome.pos), tt))


def _figures_of(outcome, horizon: float) -> dict:
    return dict(
        eta={s: outcome.eta(s) for s in (0.25, 0.5, 0.75)},
        t50=outcome.time_to(0.5),
        final=outcome.final_pos,
        expected=_expected(outcome, horizon),
        duration=float(outcome.t_s[-1] - outcome.t_s[0]),
    )


def lawnmower_lanes(hull_xy: np.ndarray, spacing: float, angle_deg: float, start=None) -> np.ndarray:
    """QGroundControl's survey: lanes ``spacing`` apart across the convex polygon ``hull_xy``
    (m, 2) at ``angle_deg`` (of the lanes, counter-clockwise from x), the first half a spacing in
    from its edge, joined as a boustrophedon from the end nearest ``start``; (n, 2) metres."""
    a = np.radians(angle_deg)
    u = np.array([np.cos(a), np.sin(a)])
    n = np.array([-u[1], u[0]])
    along, across = hull_xy @ u, hull_xy @ n
    lo, hi = across.min(), across.max()
    k = max(1, int(np.ceil((hi - lo) / spacing)))
    first = lo + 0.5 * ((hi - lo) - (k - 1) * spacing)
    poly = np.column_stack([along, across])
    lanes = []
    for c in first + spacing * np.arange(k):
        xs = []
        for p, q in zip(poly, np.roll(poly, -1, axis=0)):
            if (p[1] - c) * (q[1] - c) <= 0 and p[1] != q[1]:
                xs.append(p[0] + (c - p[1]) * (q[0] - p[0]) / (q[1] - p[1]))
        if len(xs) >= 2:
            lanes.append((min(xs), max(xs), c))
    pts = []
    for i, (x0, x1, c) in enumerate(lanes):
        ends = [(x0, c), (x1, c)] if i % 2 == 0 else [(x1, c), (x0, c)]
        pts += ends
    xy = np.array([[x * u[0] + y * n[0], x * u[1] + y * n[1]] for x, y in pts])
    if start is not None and len(xy):
        s = np.asarray(start, float)
        cands = [xy, xy[::-1]]
        # the other two ways: each lane flown the other way round
        if len(xy) >= 2:
            sw = xy.reshape(-1, 2, 2)[:, ::-1].reshape(-1, 2)
            cands += [sw, sw[::-1]]
        xy = min(cands, key=lambda c: float(np.linalg.norm(c[0] - s)))
        xy = np.vstack([s, xy])
    return xy


def lawnmower_tracks(
    xy: np.ndarray, terrain, *, speed: float, height: float, rights, duration: float, step, clock=None
):
    """The rigid formation abreast along ``xy`` at ``speed``, each UAV ``right`` metres across the
    local heading, ``height`` over the surface, cut at ``duration`` seconds of flight: Tracks;
    ``clock`` maps seconds of flight to the timeline's (the plan's survey windows)."""
    from fm2plan.core.geometry import path_length
    from fm2plan.core.model import Track

    seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 1e-9])
    xy = xy[keep]
    L = path_length(xy)
    s = np.arange(0.0, min(L, speed * duration) + step, step)
    s = np.minimum(s, min(L, speed * duration))
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
    p = np.column_stack([np.interp(s, cum, xy[:, 0]), np.interp(s, cum, xy[:, 1])])
    d = np.gradient(p, axis=0)
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
    right = np.column_stack([d[:, 1], -d[:, 0]])
    t = s / speed
    if clock is not None:
        t = clock(t)
    out = []
    for i, r in enumerate(rights):
        q = p + r * right
        z = terrain.height_at(q[:, 0], q[:, 1]) + height
        vz = np.concatenate([np.diff(z) / np.maximum(np.diff(t), 1e-9), [0.0]])
        out.append(
            Track(
                uav="leader" if i == 0 else f"follower-{i}",
                t=t,
                xyz=np.column_stack([q, z]),
                agl=np.full(len(t), height),
                rel_speed=np.ones(len(t)),
                speed_mps=np.full(len(t), speed),
                vz_mps=vz,
            )
        )
    return out


def new_ground(m, res) -> dict:
    """New ground per metre of the formation's path, ÷ N w (N UAVs, w one UAV's lane width).

    The area of the union of every UAV's swath (its rows' ground track buffered by w / 2, flat
    ends; shapely, no planner code) per metre of the leader's ground track, over the survey rows
    (``whole``: links between pieces included) and over the lanes alone (``lanes``: the rows whose
    nearest segment of the route is a lane, ``TRANSECT``, not a link)."""
    import shapely
    from shapely.geometry import LineString
    from shapely.ops import unary_union

    from fm2plan.core.model import SURVEY, TRANSECT
    from fm2plan.coverage.sensors import lane_spacing_of

    w = lane_spacing_of(m)
    tracks = res.formation.tracks
    lead = tracks[0]
    xy = lead.xyz[:, :2]
    survey = np.ones(len(xy), bool) if lead.phase is None else lead.phase == SURVEY
    z = res.zigzag
    segments = shapely.linestrings(np.stack([z.xy[:-1], z.xy[1:]], axis=1))
    rows, nearest = shapely.STRtree(segments).query_nearest(shapely.points(xy), all_matches=False)
    lane = np.zeros(len(xy), bool)
    lane[rows] = z.kind[:-1][nearest] == TRANSECT

    def share(mask: np.ndarray) -> float:
        swaths, length = [], 0.0
        edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
        for a, b in zip(edges[::2], edges[1::2]):
            if b - a < 2:
                continue
            for k, t in enumerate(tracks):
                line = LineString(t.xyz[a:b, :2])
                swaths.append(line.buffer(w / 2, cap_style="flat"))
                length += line.length if k == 0 else 0.0
        return unary_union(swaths).area / max(length, 1e-9) / (len(tracks) * w)

    return {"whole": share(survey), "lanes": share(survey & lane), "n": len(tracks), "w": w}


def lawnmower(m, res, outcome_pos, track_pos) -> tuple[dict, float]:
    """The best-angle lawnmower of the module docstring, its figures and its angle."""
    from scipy.spatial import ConvexHull

    from fm2plan.coverage.outcome import evaluate_search
    from fm2plan.coverage.sensors import lane_spacing_of, route_spacing_of, sensor_for
    from fm2plan.mission.sensing import abreast_columns

    terrain = res.inputs.terrain
    g = terrain.grid
    ii, jj = np.nonzero(res.zones.labels > 0)
    pts = np.column_stack(g.ij_to_xy(ii, jj))
    hull = pts[ConvexHull(pts).vertices]
    w = lane_spacing_of(m)
    n = abreast_columns(m.offsets, w)
    rights = [0.0] + [float(o[1]) for o in m.offsets] if n > 1 else [0.0]
    spacing = route_spacing_of(m)
    # the survey windows of the pos plan (all of it without sorties): the lawnmower flies then
    survey = np.ones(len(track_pos.t), bool)
    if track_pos.phase is not None:
        from fm2plan.core.model import SURVEY

        survey = track_pos.phase == SURVEY
    on = survey[:-1] & survey[1:]
    xy = track_pos.xyz[:, :2]
    seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)[on]
    dt = np.diff(track_pos.t)
    airtime = float(dt[on].sum())
    speed = float(seg.sum()) / max(airtime, 1e-9)
    flown = np.concatenate([[0.0], np.cumsum(np.where(on, dt, 0.0))])
    keep = np.concatenate([[True], np.diff(flown) > 0])
    t_wall = track_pos.t[keep]
    flown = flown[keep]

    def clock(tau):
        return np.interp(tau, flown, t_wall)

    at = m.coverage.start or (m.launch.at if m.launch else None)
    start = None
    if at is not None:
        x, y = terrain.from_lonlat(*at)
        start = (float(x[0]), float(y[0]))
    prob, outside = res.input_prob
    horizon = float(outcome_pos.t_s[-1] - outcome_pos.t_s[0])
    best = None
    for ang in ANGLES_DEG:
        tracks = lawnmower_tracks(
            lawnmower_lanes(hull, spacing, ang, start),
            terrain,
            speed=speed,
            height=m.flight.height_agl_m,
            rights=rights,
            duration=airtime,
            step=0.5 * g.cell,
            clock=clock,
        )
        o, _ = evaluate_search(
            tracks,
            sensor_for(m),
            terrain,
            prob,
            poa_outside_grid=outside,
            zone_labels=res.zones.labels,
            height_agl_m=m.flight.height_agl_m,
        )
        f = _figures_of(o, horizon)
        if best is None or f["expected"] < best[0]["expected"]:
            best = (f, ang)
    return best


def bench(name: str) -> dict:
    from fm2plan.io.outputs import plan_search
    from fm2plan.plan import team

    rows = {}
    keep = None
    ground = {}
    for pattern in ("pos", "paper"):
        m = _mission(name, pattern)
        res = team.run(m)
        ground[pattern] = new_ground(m, res)
        o = plan_search(m, res, res.formation.sortie_bounds).outcome
        if pattern == "pos":
            keep = (m, res, o)
        rows[pattern] = _figures_of(o, float(keep[2].t_s[-1] - keep[2].t_s[0]))
    m, res, o = keep
    rows["lawnmower"], angle = lawnmower(m, res, o, res.formation.tracks[0])
    return {"name": name, "rows": rows, "angle": angle, "ground": ground}


def teams(name: str = TEAMS_CASE) -> dict:
    """η at 25 / 50 / 75 %, t50, final POS and expected time (to the longer plan's end) of a
    several-team mission under ``pos`` and ``paper``: every team's tracks together, evaluated as
    the single-formation cases are (the operation's POS(t) from the first take-off)."""
    from fm2plan.coverage.outcome import evaluate_search
    from fm2plan.coverage.sensors import sensor_for
    from fm2plan.plan.teams import plan_teams

    outcomes = {}
    for pattern in ("pos", "paper"):
        m = _mission(name, pattern)
        tr = plan_teams(m, workers=1)
        prob, outside = tr.results[0].input_prob
        tracks = [t for r in tr.results for t in r.formation.tracks]
        outcomes[pattern], _ = evaluate_search(
            tracks,
            sensor_for(m),
            tr.inputs.terrain,
            prob,
            poa_outside_grid=outside,
            zone_labels=tr.zones.labels,
            height_agl_m=m.flight.height_agl_m,
        )
    horizon = max(float(o.t_s[-1] - o.t_s[0]) for o in outcomes.values())
    return {"name": name, "rows": {k: _figures_of(o, horizon) for k, o in outcomes.items()}}


def rugged(seeds, launch_km=None, endurance_s=None, mass=None) -> dict:
    """η at 25 / 50 / 75 % of each rugged mission's pos plan (module docstring); a mission the
    planner refuses counts as not meeting them, its error kept. ``mass``: its ``area.mass``
    (None: the generator's 0.6)."""
    import tempfile

    import yaml

    from fm2plan.errors import Fm2planError
    from fm2plan.io.outputs import plan_search
    from fm2plan.mission import parse_mission
    from fm2plan.plan import team
    from tests.mountains import make_mountain

    etas, refused, bounds = {}, {}, {}
    with tempfile.TemporaryDirectory(prefix="fm2plan-bench-rugged-") as tmp:
        for seed in seeds:
            y = make_mountain(Path(tmp) / f"m{seed}", seed, launch_km=launch_km, endurance_s=endurance_s)
            data = yaml.safe_load(y.read_text())
            data["coverage"]["pattern"] = "pos"
            if mass is not None:
                data["area"] = {"mass": mass}
            m = parse_mission(data, y.parent, y)
            try:
                res = team.run(m)
            except Fm2planError as e:
                refused[seed] = str(e).splitlines()[0][:80]
                continue
            o = plan_search(m, res, res.formation.sortie_bounds).outcome
            etas[seed] = [o.eta(q) for q in ETA_GOALS]
            if not _meets(etas[seed]):
                bounds[seed] = miss_bounds(m, res, o)
    met = [k for k, v in etas.items() if _meets(v)]
    return {"etas": etas, "refused": refused, "met": met, "n": len(seeds), "bounds": bounds}


def _meets(etas) -> bool:
    """Whether η at 25 / 50 / 75 % meets :data:`ETA_GOALS`."""
    return all(e is not None for e in etas) and _detection.goal_ratio(etas) >= 1.0


def miss_bounds(m, res, outcome) -> list[float | None]:
    """What bounds a mission's η at each share of :data:`ETA_GOALS`, for reading its misses: the
    smaller of two ceilings on ``POS ÷ limit``, both against the definite-range limit of the
    plan's whole effort (the limit counts every airborne metre as search effort).

    * Transits that find nothing: the limit of the survey's effort alone (the rows whose phase
      is ``survey`` at both ends, every UAV) over the limit of the whole effort.
    * The zones' reach: the probability within half the formation's lane spacing of the zones
      (where lanes ending at the zones' edges sweep), over the limit.

    Neither is a proof (a turnaround sweeps beyond the zones, a transit over the zones finds
    some); together they show a miss that no order of the same lanes can mend."""
    from dataclasses import replace

    from scipy.ndimage import distance_transform_edt

    from fm2plan.core.model import GROUND, SURVEY
    from fm2plan.coverage.limits import limits
    from fm2plan.coverage.outcome import airborne_distance
    from fm2plan.mission.sensing import route_spacing_of

    prob, _ = res.input_prob
    g = res.inputs.grid
    off_zones = distance_transform_edt(res.zones.labels == 0) * g.cell
    near = float(prob[off_zones <= 0.5 * route_spacing_of(m)].sum())
    T = float(outcome.t_s[-1] - outcome.t_s[0])
    times = outcome.t_s[0] + T * np.array(list(ETA_GOALS))
    tracks = res.formation.tracks
    airborne = airborne_distance(tracks, times)
    # the survey's ground track: every other row counted as on the ground
    survey = airborne_distance(
        [
            tr if tr.phase is None else replace(tr, phase=np.where(tr.phase == SURVEY, SURVEY, GROUND))
            for tr in tracks
        ],
        times,
    )
    effort = np.interp(times, outcome.t_s, outcome.effort_m2)
    whole = np.interp(times, outcome.t_s, outcome.limit_definite)
    lanes_only = limits(prob, g.cell_area, effort * survey / np.maximum(airborne, 1e-9))[0]
    out = []
    for w, lo in zip(whole, lanes_only):
        out.append(None if not w > 0 else float(min(1.0, lo / w, near / w)))
    return out


def _rugged_figure(label: str, r: dict) -> dict:
    from _figures import figure

    missed = [k for k in r["etas"] if k not in r["met"]]
    # each miss with the ceilings on its η (miss_bounds): "3 (≤ 0.60 / 0.84 / 0.96)"
    bounds = r.get("bounds", {})
    read = [
        f"{k} (≤ " + " / ".join("—" if b is None else f"{b:.2f}" for b in bounds[k]) + ")"
        if k in bounds
        else str(k)
        for k in missed
    ]
    worst = {
        q: min((v[i] for v in r["etas"].values() if v[i] is not None), default=None)
        for i, q in enumerate(ETA_GOALS)
    }
    print(
        f"{label}: {len(r['met'])} of {r['n']} meet η ≥ 0.6/0.8/0.8; missed "
        f"{', '.join(read) or '—'}, refused {sorted(r['refused'])}; worst η "
        + " / ".join("—" if v is None else f"{v:.2f}" for v in worst.values()),
        flush=True,
    )
    return figure(
        f"rugged missions meeting η ≥ 0.6 / 0.8 / 0.8 under pos, {label}",
        len(r["met"]) / r["n"],
        "",
        goal=(">=", 1.0),
        digits=2,
        note=f"{len(r['met'])} of {r['n']}; missed {', '.join(read) or '—'}, refused "
        f"{sorted(r['refused']) or '—'}; worst η "
        + " / ".join("—" if v is None else f"{v:.2f}" for v in worst.values()),
    )


def _print_case(label: str, f: dict) -> None:
    """One case's line of η at 25 / 50 / 75 %, t50, E[T] and final POS (``_figures_of``)."""
    print(
        f"{label}: η 25/50/75 % = "
        + " / ".join("—" if v is None else f"{v:.2f}" for v in f["eta"].values())
        + f"; t50 {_hm(f['t50'])}; E[T] {_hm(f['expected'])}; final POS {f['final']:.3f}"
        f" of {_hm(f['duration'])}",
        flush=True,
    )


def _eta_figures(label: str, pos: dict, paper: dict, note) -> list[dict]:
    """The η(25 / 50 / 75 %) figures of ``pos`` beside ``paper`` (goals 0.6 / 0.8 / 0.8),
    ``note(share)`` in each."""
    from _figures import figure

    return [
        figure(
            f"η({int(100 * s)} %) of pos, {label}",
            pos["eta"][s],
            "",
            goal=(">=", 0.6 if s == 0.25 else 0.8),
            peer=paper["eta"][s],
            peer_name="paper",
            digits=2,
            note=note(s),
        )
        for s in (0.25, 0.5, 0.75)
    ]


def _expected_figure(name: str, pos: dict, paper: dict, note: str) -> dict:
    """The expected time to detection of ``pos`` beside ``paper``, minutes."""
    from _figures import figure

    return figure(
        f"expected time to detection of pos, {name}",
        pos["expected"] / 60.0,
        "min",
        peer=paper["expected"] / 60.0,
        peer_name="paper",
        digits=0,
        note=note,
    )


def figures(quick: bool = False) -> list[dict]:
    from _figures import figure

    out = []
    for name in CASES[:1] if quick else CASES:
        r = bench(name)
        for pattern, f in r["rows"].items():
            label = pattern if pattern != "lawnmower" else f"lawnmower at {r['angle']}°"
            _print_case(f"{name}, {label}", f)
        pos, paper, lm = (r["rows"][k] for k in ("pos", "paper", "lawnmower"))
        out += _eta_figures(
            name, pos, paper, lambda s: f"lawnmower {lm['eta'][s]:.2f}" if lm["eta"][s] is not None else ""
        )
        g = r["ground"]
        print(
            f"{name}: new ground per metre of path ÷ N w, lanes / whole: pos "
            f"{g['pos']['lanes']:.2f} / {g['pos']['whole']:.2f}, paper {g['paper']['lanes']:.2f} / "
            f"{g['paper']['whole']:.2f} (N {g['pos']['n']}, w {g['pos']['w']:.0f} m)",
            flush=True,
        )
        out.append(
            figure(
                f"new ground per metre of the formation's lanes ÷ N w, pos, {name}",
                g["pos"]["lanes"],
                "",
                goal=(">=", 0.9),
                peer=g["paper"]["lanes"],
                peer_name="paper",
                digits=2,
                note=f"the whole survey, links between pieces included: pos {g['pos']['whole']:.2f}, "
                f"paper {g['paper']['whole']:.2f}",
            )
        )
        out.append(
            _expected_figure(
                name,
                pos,
                paper,
                f"lawnmower {lm['expected'] / 60.0:.0f} min at {r['angle']}° (simple model); "
                f"t50 pos {_hm(pos['t50'])}, paper {_hm(paper['t50'])}, lawnmower {_hm(lm['t50'])}",
            )
        )
    r = teams() if not quick else {"name": TEAMS_CASE, "rows": {}}
    for pattern, f in r["rows"].items():
        _print_case(f"{r['name']}, {pattern}", f)
    pos, paper = r["rows"].get("pos"), r["rows"].get("paper")
    if pos:
        out += _eta_figures(
            f"{r['name']} (every team's tracks)",
            pos,
            paper,
            lambda s: "no lawnmower: one per sector would be the teams' split, not QGC's survey",
        )
        out.append(
            _expected_figure(
                r["name"],
                pos,
                paper,
                f"t50 pos {_hm(pos['t50'])}, paper {_hm(paper['t50'])}; final POS pos "
                f"{pos['final']:.3f}, paper {paper['final']:.3f}",
            )
        )
    out.append(
        _rugged_figure(
            "triangles, 120 m ceiling, no launch site", rugged(RUGGED_SEEDS[:4] if quick else RUGGED_SEEDS)
        )
    )
    out.append(
        _rugged_figure(
            "the same from a site 2 km away, 30-min battery",
            rugged(SORTIE_SEEDS[:2] if quick else SORTIE_SEEDS, launch_km=2.0, endurance_s=1800.0),
        )
    )
    # the same missions at the default area.mass: under the generator's 0.6 the zones hold less
    # than the plans' flight time could find, which caps η below the goals on some of them
    # (report.json warns: fm2plan.io.report.reach_warning)
    out.append(
        _rugged_figure(
            f"no launch site, area.mass {DEFAULT_MASS:g} (the default)",
            rugged(RUGGED_SEEDS[:4] if quick else RUGGED_SEEDS, mass=DEFAULT_MASS),
        )
    )
    out.append(
        _rugged_figure(
            f"from a site 2 km away, 30-min battery, area.mass {DEFAULT_MASS:g} (the default)",
            rugged(
                SORTIE_SEEDS[:2] if quick else SORTIE_SEEDS,
                launch_km=2.0,
                endurance_s=1800.0,
                mass=DEFAULT_MASS,
            ),
        )
    )
    return out


if __name__ == "__main__":
    figures("--quick" in sys.argv)
