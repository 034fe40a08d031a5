"""Formations flown over the routes of ``coverage.pattern: pos``, run as a user runs them.

The pos route reverses where the paper's zigzag never does: a single-lane sortie whose lane
starts by the launch site flies back along it to land, a link between two pieces of one lane
runs back over the lane's overrun, and its U-turns between cut lanes may be flown the other way
round. Each test sets ``coverage.pattern: pos`` on a mission of the suite that the planner
refused (before the fixes named in each test), runs ``fm2plan run`` and judges only the output
rows: the exact separation of every pair of UAVs between rows (both linear in between), each
UAV's height over the mission's DEM read with rasterio (:class:`tests.flight_checks.Surface`),
the battery per sortie, and the repository's checker (:func:`tests.flight_checks.check_run`).
A formation-level test gives the multirotor case without a mission: a line whose leader flies
back along its own track.
"""

from __future__ import annotations

import copy
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from fm2plan.cli import app
from tests import sortie_checks as sc
from tests.flight_checks import COVERAGE_ITEMS, Surface, check_run, min_distance_linear
from tests.test_formation import FW

runner = CliRunner()


def _run(mission: Path, out: Path):
    return runner.invoke(app, ["run", str(mission), "--out", str(out), "-q"])


def _set_pos(mission: Path) -> dict:
    m = yaml.safe_load(mission.read_text())
    m.setdefault("coverage", {})["pattern"] = "pos"
    mission.write_text(yaml.safe_dump(m, sort_keys=False))
    return m


def _tracks(out: Path) -> dict[str, dict]:
    return {p.stem: sc.read_rows(p) for p in sorted(out.glob("*.csv"))}


def _min_separation(tracks: dict[str, dict]) -> float:
    """The least distance of any two UAVs at any instant, both flying straight between their
    rows (exact), over the times both are airborne (the rows of a sortie's ground phase, on
    their spots before take-off and after landing, are left out)."""
    best = math.inf
    names = sorted(tracks)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            A, B = tracks[a], tracks[b]
            ts = np.union1d(A["t_s"], B["t_s"])
            ts = ts[(ts >= max(A["t_s"][0], B["t_s"][0])) & (ts <= min(A["t_s"][-1], B["t_s"][-1]))]
            d = np.column_stack(
                [
                    np.interp(ts, A["t_s"], A[k]) - np.interp(ts, B["t_s"], B[k])
                    for k in ("x_m", "y_m", "alt_m")
                ]
            )
            dist = min_distance_linear(d[:-1], d[1:])
            air = np.ones(len(ts) - 1, bool)
            for T in (A, B):
                if "phase" in T:
                    ground = T["phase"] == "ground"
                    on = np.interp(ts, T["t_s"], ground.astype(float)) > 0.5
                    air &= ~(on[:-1] | on[1:])
            best = min(best, float(dist[air].min()))
    return best


def _min_agl(tracks: dict[str, dict], surface: Surface) -> float:
    """The least height over the DEM of any airborne row of any UAV (the ground phase left out)."""
    low = math.inf
    for T in tracks.values():
        z = T["alt_m"] - surface(T["x_m"], T["y_m"])
        if "phase" in T:
            z = z[~np.isin(T["phase"], ["ground", "takeoff", "landing"])]
        low = min(low, float(np.nanmin(z)))
    return low


def _judge(mission: Path, out: Path, *, skip=COVERAGE_ITEMS) -> dict:
    from fm2plan.mission import load_mission

    m = load_mission(mission)
    assert m.coverage.pattern == "pos"
    rep = json.loads((out / "report.json").read_text())
    tracks = _tracks(out)
    assert len(tracks) == 1 + len(m.offsets)
    assert _min_separation(tracks) >= m.formation.min_separation_m - 0.05
    assert _min_agl(tracks, Surface(m.terrain, rep["crs"])) >= m.flight.min_agl_m - 1.0
    res = check_run(mission, out)
    v = [x for x in res["violations"] if not x.startswith(skip)]
    assert v == [], v[:20]
    return rep


# ---------------------------------------------------------------------------------------------
# multirotors: a follower pressed by the leader against the one behind it


def test_a_line_whose_leader_flies_back_along_its_track_keeps_apart():
    """A multirotor line (55 m, 110 m behind, 35 m apart) whose leader turns on the spot and
    flies back along its own track: the first follower meets the leader head-on with the
    second right behind it. Before the fix (:func:`fm2plan.flight.formation.safety.enforce`
    moving the followers in one order, the later ones holding) the first had no move and the
    plan was refused; now the second gives way first. The tracks keep the separation over
    every segment (exact, linear motion) and the height everywhere."""
    from fm2plan.core.clearance import Clearance
    from fm2plan.core.envelope import Envelope
    from fm2plan.core.model import Grid, Path3D
    from fm2plan.core.terrain import Terrain
    from fm2plan.flight.formation import formation

    H = np.zeros((80, 40))
    terrain = Terrain.from_array(H, Grid("EPSG:32619", 0.0, 0.0, 10.0, H.shape[0], H.shape[1]))
    x = np.concatenate([np.linspace(200.0, 1200.0, 101), np.linspace(1200.0, 200.0, 101)[1:]])
    xyz = np.column_stack([x, np.full_like(x, 400.0), np.full_like(x, 60.0)])
    f = formation(
        Path3D(xyz=xyz, agl=np.full(len(x), 60.0), ideal=xyz.copy()),
        terrain,
        offsets=((55.0, 0.0, 0.0), (110.0, 0.0, 0.0)),
        envelope=Envelope(max_speed_mps=10.0, cruise_speed_mps=10.0),
        min_separation_m=35.0,
        height_agl_m=60.0,
        cycle_s=4.0,
        window_m=None,
        cell_z_m=10.0,
        saturation_m=30.0,
        clearance=Clearance(min_agl_m=30.0),
    )
    P = np.stack([tr.xyz for tr in f.tracks])
    for a in range(3):
        assert (P[a, :, 2] - 0.0).min() >= 30.0 - 1e-6
        for b in range(a + 1, 3):
            d = P[a] - P[b]
            assert min_distance_linear(d[:-1], d[1:]).min() >= 35.0 - 1e-6
    # the leader did fly back through where its followers were: they passed it
    lead_x = P[0, :, 0]
    back = np.argmax(lead_x)
    assert lead_x[back] > 1150.0 and P[1, -1, 0] < 400.0 and P[2, -1, 0] < 400.0


@pytest.mark.slow
def test_a_too_short_endurance_under_pos_states_a_minimum_that_plans(tmp_path):
    """The sorties scenario of ``tests/test_sorties.py`` (a multirotor line by a no-fly strip
    and a mast) under pos: its first lane starts by the launch site, so the single-lane sortie
    of it flies back along the lane to land, climbing to its transit level at the turn. The
    too-short endurance is refused naming the minimum (it was refused in the formation stage:
    a follower pressed between the leader and the one behind had no move), and the minimum
    plans: every sortie within the battery, the separation and the height on every row."""
    s = sc.sortie_scenario(tmp_path / "s", 0, kind="ridged", vehicle="multirotor", shape="line")
    m = copy.deepcopy(s["mission"])
    m["launch"] = {"at": list(s["launch"])}
    m["coverage"]["pattern"] = "pos"
    m["flight"]["endurance_s"] = 200.0
    folder = Path(s["folder"])  # the mission's files are named relative to it
    short = sc.write_mission(folder / "short.yaml", m)
    r = _run(short, folder / "short")
    assert r.exit_code == 1, r.output
    line = r.output.strip().splitlines()[-1]
    assert "flight.endurance_s" in line, line
    minimum = math.ceil(float(re.search(r"at least about (\d+(?:\.\d+)?) s", line).group(1)))
    m["flight"]["endurance_s"] = minimum
    path = sc.write_mission(folder / "minimum.yaml", m)
    out = folder / "minimum"
    r = _run(path, out)
    assert r.exit_code == 0, r.output
    rep = _judge(path, out)
    budget = minimum * (1.0 - 0.2)  # the default reserve
    assert max(x["airborne_s"] for x in rep["sorties"]) <= budget + 1e-3
    for T in _tracks(out).values():  # the battery per sortie, lift-off to touchdown on the rows
        for idx in sc.sorties_of(T):
            air = idx[T["phase"][idx] != "ground"]
            assert T["t_s"][air[-1]] - T["t_s"][air[0]] <= budget + 1e-3


@pytest.mark.slow
def test_a_line_over_the_links_of_pos_pieces_keeps_apart(tmp_path):
    """Random coast scenario 202 (a multirotor line of three, 115 m apart, 55 m separation,
    launched from a site): under pos a link from one piece to the next runs back over the lane
    it just flew (the cut's overrun), the leader flying back through its line. It was refused
    (a follower with no move); now it plans within every invariant."""
    from tests.scenarios import add_launch, make_scenario

    mission = make_scenario(tmp_path / "scenario", 202, kind="coast", vehicle="multirotor", shape="line")
    add_launch(mission)
    _set_pos(mission)
    out = tmp_path / "out"
    r = _run(mission, out)
    assert r.exit_code == 0, r.output
    _judge(mission, out, skip=())


# ---------------------------------------------------------------------------------------------
# fixed-wings: a Dubins join that looped over a no-fly cell


@pytest.mark.slow
def test_a_fixed_wing_line_under_pos_turns_clear_of_the_cliffs(tmp_path):
    """Canyon seed 7 under a 150 m ceiling, a fixed-wing line: pos flies a U-turn between two
    lanes 150 m apart the other way round from the paper's zigzag; the straight middle of the
    link, shorter than the turn's diameter, was joined from the lane by a Dubins loop of about
    700 m out over the cliffs the band forbids, and the plan was refused ("two UAVs come 77.4 m
    apart in the turns", min_separation_m 30). A fixed-wing's zones are now flown whole under
    pos (as the paper's lanes), and a loop over a no-fly cell is one bulb turn
    (:func:`test_a_fixed_wing_u_turn_by_a_no_fly_zone_is_one_bulb_turn`): the plan keeps the
    band, the separation and the height on every row."""
    from tests.mountains import make_mountain

    mission = make_mountain(
        tmp_path / "m", 7, kind="canyon", vehicle="fixed-wing", shape="line", request="150"
    )
    _set_pos(mission)
    out = tmp_path / "out"
    r = _run(mission, out)
    assert r.exit_code == 0, r.output
    _judge(mission, out)


def _rounded(pts: np.ndarray, r: float, step: float = 5.0) -> np.ndarray:
    """The polyline ``pts`` with each corner rounded (a quadratic Bézier from ``r`` before the
    corner to ``r`` after it, as the smooth stage rounds them), resampled every ``step``."""
    out = [pts[0]]
    for a, b, c in zip(pts[:-2], pts[1:-1], pts[2:]):
        p = b + r * (a - b) / np.linalg.norm(a - b)
        q = b + r * (c - b) / np.linalg.norm(c - b)
        t = np.linspace(0.0, 1.0, 12)[:, None]
        out += list((1 - t) ** 2 * p + 2 * (1 - t) * t * b + t**2 * q)
    out.append(pts[-1])
    out = np.array(out)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(out, axis=0), axis=1))])
    u = np.linspace(0.0, s[-1], int(s[-1] / step) + 1)
    return np.column_stack([np.interp(u, s, out[:, 0]), np.interp(u, s, out[:, 1])])


def test_a_fixed_wing_u_turn_by_a_no_fly_zone_is_one_bulb_turn():
    """Two lanes 150 m apart ending 60 m short of a no-fly zone, joined by a 150 m link whose
    corners are rounded: the link's straight middle, shorter than the fixed-wing's turn
    diameter, was joined from each lane by a Dubins loop reaching 110 m beyond the lanes' ends,
    into the no-fly zone, and the plan was refused (the message blamed the separation). Now
    the lanes are joined by one bulb turn: every sample of every UAV keeps off the zone, the
    separation holds over every segment and the fixed-wing never flies below its minimum
    speed."""
    from fm2plan.core.clearance import Clearance
    from fm2plan.core.model import Grid, Path3D
    from fm2plan.core.terrain import Terrain
    from fm2plan.flight.formation import formation

    H = np.zeros((260, 160))
    terrain = Terrain.from_array(H, Grid("EPSG:32619", 0.0, 0.0, 10.0, H.shape[0], H.shape[1]))
    xy = _rounded(np.array([[2200.0, 1050.0], [900.0, 1050.0], [900.0, 900.0], [2200.0, 900.0]]), 45.0)
    no_fly = np.zeros(H.shape, bool)
    no_fly[:84, :] = True  # x < 840 m: 60 m beyond the lanes' ends at x = 900 m
    env = FW  # tests/test_formation.py's fixed-wing
    xyz = np.column_stack([xy, np.full(len(xy), 60.0)])
    f = formation(
        Path3D(xyz=xyz, agl=np.full(len(xy), 60.0), ideal=xyz.copy()),
        terrain,
        offsets=((100.0, 0.0, 0.0),),
        envelope=env,
        min_separation_m=40.0,
        height_agl_m=60.0,
        cycle_s=4.0,
        window_m=None,
        cell_z_m=10.0,
        saturation_m=30.0,
        clearance=Clearance(min_agl_m=30.0, no_fly_flight=no_fly),
    )
    P = np.stack([tr.xyz for tr in f.tracks])
    assert P[..., 0].min() >= 840.0 + 5.0  # off the no-fly cells (their centres from 845 m)
    d = P[0] - P[1]
    assert min_distance_linear(d[:-1], d[1:]).min() >= 40.0 - 1e-6
    for tr in f.tracks:
        v = np.linalg.norm(np.diff(tr.xyz, axis=0), axis=1) / np.diff(tr.t)
        assert v.min() >= env.min_speed_mps * (1.0 - 1e-6)
    # the turn is flown: both lanes' ends are reached (within the turn's rounding)
    assert P[0, :, 0].min() < 900.0


@pytest.mark.slow
def test_fixed_wing_sorties_under_pos_from_a_site_beyond_cliffs_plan(tmp_path):
    """A fixed-wing line launched 6 km from canyon zones under a 150 m ceiling, under pos: the
    zones' lanes cut at density levels ended at a cut beside the band's cliffs, where a bulb
    turn over a cliff broke the ceiling; the place cut out then severed the site's piece, and
    the mission was refused ("no search zone can be reached"). A fixed-wing's zones are flown
    whole (its turns need the lanes' turnaround), in the pos order: it plans, every sortie
    within the battery, the band, the separation and the height on every row."""
    from tests.mountains import make_mountain

    mission = make_mountain(
        tmp_path / "m",
        5,
        kind="canyon",
        vehicle="fixed-wing",
        shape="line",
        request="150",
        launch_km=6.0,
        endurance_s=2400.0,
    )
    m = _set_pos(mission)
    out = tmp_path / "out"
    r = _run(mission, out)
    assert r.exit_code == 0, r.output
    rep = _judge(mission, out)
    budget = float(m["flight"]["endurance_s"]) * (1.0 - float(m["flight"].get("reserve", 0.2)))
    assert max(x["airborne_s"] for x in rep["sorties"]) <= budget + 1e-3
