"""A multirotor's transits under ``coverage.pattern: pos`` (issue 22): each UAV's own bounds, and
the shape closed.

- :meth:`fm2plan.flight.transit.TransitLevel.slot_bounds` against the mission's DEM read
  independently (:class:`tests.flight_checks.Surface`), sampled densely around every UAV's slot:
  no UAV at the shape's level under the leader's floor is below its own clearance, none at the
  leader's top is above the ceiling over its own ground, and the band is wider than the disc of
  the formation's whole reach it replaced.
- A rugged mission flown from a site: on the transit rows the followers fly the closed shape
  (``transit_scale`` of their offsets), the shape stats leave those rows out, and the transits
  are shorter than the same mission flown with the whole shape; the independent checker passes
  both.
- A 30-minute sortie mission 6 km from its site over mountains plans (the whole shape could not:
  every one-lane sortie was over the battery), within the transit budget on the rows.
- The closed shape's slots over a transit are smoothed upward only by what they rise over the
  leader's profile (:func:`fm2plan.flight.formation.geometry.smoothed_up` with ``base``), so the
  followers fly its climbs and descents, not a running maximum ahead of every rise.
- A transit that comes down a canyon onto the survey holds the shape closed until the leader
  is within twice ``height_agl_m`` of the survey's height (``transit_hold`` against a brute force over
  the samples ahead), and a follower does not come down a wall to climb back with the leader
  (``no_dips_to_top``: over its heights, without a dip, the lowest such profile), and its
  climb and descent there are spread evenly (``even_rates`` against a loop over its
  definition).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from fm2plan.cli import app
from fm2plan.mission import load_mission
from tests.flight_checks import Surface, check_run
from tests.mountains import canyon_from_site, make_mountain
from tests.sortie_checks import assert_transit_budget, lift_touch, read_rows, sorties_of

runner = CliRunner()


def _level(path: Path, *, per_slot: bool):
    from fm2plan.flight.formation.config import transit_scale
    from fm2plan.flight.transit import TransitLevel
    from fm2plan.plan.team import build_clearance, load_inputs

    m = load_mission(path)
    inputs = load_inputs(m)
    clearance = build_clearance(m, inputs)
    off = np.asarray(m.offsets, float).reshape(-1, 3)
    closed = off * transit_scale(off, m.formation.min_separation_m)
    level = TransitLevel.of(m, clearance, closed, cell_m=inputs.terrain.grid.cell, per_slot=per_slot)
    return m, inputs.terrain, level, closed


def _bent_leg(t, m, path: Path) -> np.ndarray:
    """From the launch site to the first component's mean with a 40° bend half way, every 7 m
    (as densely as the smoothed legs)."""
    x0, y0 = t.from_lonlat(np.array([m.launch.at[0]]), np.array([m.launch.at[1]]))
    lon, lat = yaml.safe_load(path.read_text())["probability"]["gaussians"]["components"][0]["mean"]
    x1, y1 = t.from_lonlat(np.array([lon]), np.array([lat]))
    a, b = np.array([x0[0], y0[0]]), np.array([x1[0], y1[0]])
    d = b - a
    c = np.cos(np.radians(20.0)), np.sin(np.radians(20.0))
    mid = a + 0.5 * np.array([c[0] * d[0] - c[1] * d[1], c[1] * d[0] + c[0] * d[1]]) / c[0]
    pts = []
    for p, q in ((a, mid), (mid, b)):
        n = int(np.hypot(*(q - p)) // 7.0) + 1
        pts.append(p + np.linspace(0.0, 1.0, n, endpoint=False)[:, None] * (q - p))
    return np.vstack(pts + [b[None]])


@pytest.mark.parametrize("seed,request_", [(2, "120"), (5, "150"), (8, "120"), (11, "none")])
def test_each_uav_keeps_its_own_clearance_and_ceiling_within_the_slot_bounds(tmp_path, seed, request_):
    path = make_mountain(tmp_path, seed, request=request_, launch_km=6.0, endurance_s=1800.0, pattern="pos")
    m, t, level, closed = _level(path, per_slot=True)
    xy = _bent_leg(t, m, path)
    floor, top = level.slot_bounds(xy, t)
    surface = Surface(m.terrain, t.crs)
    # every UAV's position: its slot in the frame of the leg's local direction (the frame the
    # bounds take beside the one a cycle around), a point of the leg's every 7 m
    d = np.gradient(xy, axis=0)
    d /= np.hypot(d[:, 0], d[:, 1])[:, None]
    hx, hy = d[:, 0], d[:, 1]
    # a follower keeps half-way to the height asked over its ground at least (the formation's floor)
    lift = min(m.smoothing.saturation_m, m.flight.height_agl_m - m.flight.min_agl_m)
    floor_at = m.flight.min_agl_m + 0.5 * max(m.terrain.cell_z_m, lift)
    uavs = [(0.0, 0.0, 0.0, m.flight.min_agl_m)] + [(b, r, u, floor_at) for b, r, u in closed]
    ceiling = m.airspace.ceiling_agl_m
    for b, r, u, clear in uavs:
        x = xy[:, 0] - b * hx + r * hy
        y = xy[:, 1] - b * hy - r * hx
        # the ground under the UAV and under its way to the next point (8 samples between)
        f = np.linspace(0.0, 1.0, 8)
        gx = x[:-1, None] + f[None] * np.diff(x)[:, None]
        gy = y[:-1, None] + f[None] * np.diff(y)[:, None]
        g = surface(gx.ravel(), gy.ravel()).reshape(gx.shape)
        high = np.maximum(
            np.concatenate([g.max(axis=1), [g[-1, -1]]]), np.concatenate([[g[0, 0]], g.max(axis=1)])
        )
        low = np.minimum(
            np.concatenate([g.min(axis=1), [g[-1, -1]]]), np.concatenate([[g[0, 0]], g.min(axis=1)])
        )
        # the UAV at the shape's level over the leader's floor keeps its clearance over its ground
        assert np.all(floor + u >= high + clear - 1e-6), (b, r, float(np.max(high + clear - floor - u)))
        if ceiling is not None:  # and at the leader's top, the ceiling over its ground
            assert np.all(top + u <= low + ceiling + 1e-6), (b, r, float(np.max(top + u - low - ceiling)))
    # no narrower than the disc of the whole reach (TransitLevel.bounds without per_slot)
    _, _, disc, _ = _level(path, per_slot=False)
    f0, t0 = disc.bounds(xy, t)
    assert np.median(f0 - floor) >= 5.0, np.median(f0 - floor)
    if ceiling is not None:
        width, width0 = np.median(top - floor), np.median(t0 - f0)
        assert width >= width0 + 10.0, (width, width0)


def _medians(checked: dict) -> dict[str, float]:
    """Every UAV's median height over its ground on all its airborne rows (take-off, landing
    and ground rows left out), by CSV name: the independent checker's ``median_agl_m``."""
    return {uav: facts["median_agl_m"] for uav, facts in checked["uavs"].items()}


def _transit_s(lead: dict) -> float:
    """The time of the transit and return rows (to the next row of the same phase)."""
    keep = np.isin(lead["phase"], ("transit", "return"))
    same = keep[:-1] & keep[1:] & (lead["phase"][:-1] == lead["phase"][1:])
    return float(np.diff(lead["t_s"])[same].sum())


def test_the_formation_flies_its_transits_closed_and_sooner(tmp_path, monkeypatch):
    import fm2plan.flight.formation.multirotor as MR
    import fm2plan.plan.sorties as P
    from fm2plan.flight.formation.config import transit_scale

    y = make_mountain(
        tmp_path, 4, launch_km=2.0, endurance_s=1800.0, pattern="pos", formats=("geojson", "csv")
    )
    m = yaml.safe_load(y.read_text())
    runs = {}
    for name in ("closed", "whole"):
        with monkeypatch.context() as mp:
            if name == "whole":  # the whole shape on the transits (each UAV's own band kept)
                mp.setattr(P, "transit_scale", lambda off, sep: 1.0)
                mp.setattr(MR, "compact_scales", lambda scale, why, hold, s_min: (scale, why))
            out = tmp_path / name
            r = runner.invoke(app, ["run", str(y), "--out", str(out), "-q", "--workers", "1"])
            assert r.exit_code == 0, r.output
        assert check_run(y, out)["violations"] == [], name
        runs[name] = (out, json.loads((out / "report.json").read_text()))
    out, rep = runs["closed"]
    lead = read_rows(out / "leader.csv")
    mission = load_mission(y)
    off = np.asarray(mission.offsets, float).reshape(-1, 3)
    s = transit_scale(off, mission.formation.min_separation_m)
    assert s < 0.5
    assert _transit_s(lead) < _transit_s(read_rows(runs["whole"][0] / "leader.csv")) - 20.0
    # the transit rows a fade (the followers' ramp to their own ground: 12 m/s, a 1.5 m/s
    # descent, tests/mountains.py) away from the survey
    ramp_m = 2.0 * m["flight"]["height_agl_m"] * 12.0 / 1.5
    for i, (b, r, _) in enumerate(off, start=1):
        f = read_rows(out / f"follower-{i}.csv")
        d = np.hypot(f["x_m"] - lead["x_m"], f["y_m"] - lead["y_m"])
        mid = np.zeros(len(d), bool)
        for k in np.unique(lead["sortie"]):
            for ph in ("transit", "return"):
                rows = np.flatnonzero((lead["sortie"] == k) & (lead["phase"] == ph))
                if len(rows) < 3:
                    continue
                xy = np.column_stack([lead["x_m"][rows], lead["y_m"][rows]])
                arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
                # away from the survey's end of the leg by the ramp, and from the site's by 100 m
                far = (arc <= arc[-1] - ramp_m) if ph == "transit" else (arc >= ramp_m)
                far &= (arc >= 100.0) if ph == "transit" else (arc <= arc[-1] - 100.0)
                mid[rows[far]] = True
        assert mid.sum() > 50
        nominal = float(np.hypot(b, r))
        assert np.median(d[mid] / nominal) == pytest.approx(s, abs=0.03)
        assert np.median(d[lead["phase"] == "survey"] / nominal) > 0.95
        stats = next(u for u in rep["uavs"] if u["uav"] == f"follower-{i}")["shape_scale"]
        assert stats["share_transit"] > 0.2 and stats["median"] > 0.95
    assert not [w for w in rep["warnings"] if "of its shape" in w]


def test_a_sortie_mission_six_km_from_its_site_plans_within_the_transit_budget(tmp_path, monkeypatch):
    import fm2plan.flight.formation.multirotor as MR
    import fm2plan.plan.sorties as P

    y = make_mountain(
        tmp_path, 12, launch_km=6.0, endurance_s=1800.0, pattern="pos", formats=("geojson", "csv")
    )
    with monkeypatch.context() as mp:  # the whole shape: every one-lane sortie over the battery
        mp.setattr(P, "transit_scale", lambda off, sep: 1.0)
        mp.setattr(MR, "compact_scales", lambda scale, why, hold, s_min: (scale, why))
        r = runner.invoke(app, ["run", str(y), "--out", str(tmp_path / "whole"), "-q", "--workers", "1"])
        assert r.exit_code == 1 and "flight.endurance_s" in r.output, r.output
    out = tmp_path / "closed"
    r = runner.invoke(app, ["run", str(y), "--out", str(out), "-q", "--workers", "1"])
    assert r.exit_code == 0, r.output
    assert check_run(y, out)["violations"] == []
    flight = yaml.safe_load(y.read_text())["flight"]
    budget = float(flight["endurance_s"]) * (1.0 - float(flight.get("reserve", 0.2)))
    for name in ("leader", "follower-1", "follower-2"):
        rows = read_rows(out / f"{name}.csv")
        for k, idx in enumerate(sorties_of(rows), start=1):
            lift, touch = lift_touch(rows, idx)  # the battery's count: lift-off to touchdown
            air = rows["t_s"][touch] - rows["t_s"][lift]
            assert air <= budget + 1e-6, (name, k, air)
            if name != "leader":
                continue
            # transit + return within 1.5 x their ground length / max speed + 120 s
            one = {key: v[idx] for key, v in rows.items()}
            keep = np.isin(one["phase"], ("transit", "return"))
            same = keep[:-1] & keep[1:]
            length = float(np.hypot(np.diff(one["x_m"]), np.diff(one["y_m"]))[same].sum())
            assert length > 9000.0
            assert _transit_s(one) <= 1.5 * length / float(flight["max_speed_mps"]) + 120.0


@pytest.mark.parametrize("seed,km", [(3, 6.0), (8, 6.0), (10, 5.0), (11, 6.0)])
def test_the_fastest_leg_within_the_band_bends_as_the_formation_can_fly(tmp_path, seed, km, monkeypatch):
    """The band's LP counts no acceleration: without its bend term it flew steps (flat, then a
    near-vertical drop) that the formation flies 20-50 % slower than the LP counts. With it the
    fastest and the lowest fast legs, timed as the formation flies them, are never slower, and
    faster on some legs."""
    import dataclasses

    from fm2plan.flight.time_model import formation_seconds, lifted_xyz

    path = make_mountain(tmp_path, seed, request="120", launch_km=km, endurance_s=1800.0, pattern="pos")
    m, t, level, _ = _level(path, per_slot=True)
    assert level.curve_m == pytest.approx(m.envelope.cruise_speed_mps**2 / m.envelope.max_accel_mps2)
    steps = dataclasses.replace(level, curve_m=None)
    p, _ = lifted_xyz(_bent_leg(t, m, path), t, m.flight.height_agl_m)
    gain = []
    for low in (False, True):
        took = {}
        for name, lv in (("bends", level), ("steps", steps)):
            z = lv.band(p, t, low=low)
            took[name] = formation_seconds(lv.formation_xyz(np.column_stack([p[:, :2], z]), t), m.envelope)
        assert took["bends"] <= took["steps"] + 1.0, (low, took)
        gain.append(took["steps"] / took["bends"])
    assert max(gain) >= 1.01, gain  # 1.02-1.41 on these legs


def _both_aims(tmp_path, monkeypatch, seed, request_, km, before):
    """A rugged leg from the launch site (:func:`_bent_leg`) flown as the lowest of the fastest
    legs with the aim of now and with ``before`` (a stand-in for
    ``TransitLevel.slot_levels``): for each, the formation's time and every UAV's median height
    over its own ground (the independent surface), leader first."""
    from fm2plan.flight.time_model import formation_seconds, lifted_xyz
    from fm2plan.flight.transit import TransitLevel

    path = make_mountain(
        tmp_path / str(seed), seed, request=request_, launch_km=km, endurance_s=1800.0, pattern="pos"
    )
    m, t, level, _ = _level(path, per_slot=True)
    surface = Surface(m.terrain, t.crs)
    p, _ = lifted_xyz(_bent_leg(t, m, path), t, m.flight.height_agl_m)
    runs = []
    for old in (False, True):
        with monkeypatch.context() as mp:
            if old:
                mp.setattr(TransitLevel, "slot_levels", before)
            z = level.band(p, t, low=True)
        pos = level.formation_xyz(np.column_stack([p[:, :2], z]), t)
        agl = [float(np.median(u[:, 2] - surface(u[:, 0], u[:, 1]))) for u in pos]
        runs.append((formation_seconds(pos, m.envelope), agl))
    return runs, level


def test_the_lowest_fast_leg_aims_at_the_height_asked_over_each_uav(tmp_path, monkeypatch):
    """Under a ceiling the lowest of the fastest legs aims at the height asked over the highest
    ground under each UAV. It used to aim at each UAV's floor plus ``height_agl_m - min_agl_m``,
    which for a follower (kept at the formation's floor, above ``min_agl_m``) is that much
    higher. Now, on four rugged legs, it is as fast, its followers fly no higher over their own
    ground, and lower on some."""
    from fm2plan.flight.transit import TransitLevel

    levels = TransitLevel.slot_levels

    def old(self, xy, terrain, below=False):  # the aim of before: each UAV's floor plus the lift
        floor, top, _ = levels(self, xy, terrain)
        return floor, top, floor + self.lift_m

    gains = []
    for seed, km, request_ in ((4, 6.0, "120"), (12, 6.0, "120"), (5, 6.0, "150"), (9, 2.0, "120")):
        ((t_new, agl_new), (t_old, agl_old)), _ = _both_aims(tmp_path, monkeypatch, seed, request_, km, old)
        agl_new, agl_old = agl_new[1:], agl_old[1:]  # the followers
        assert t_new <= t_old * 1.005 + 1.0, (seed, t_new, t_old)
        assert all(a <= b + 1.0 for a, b in zip(agl_new, agl_old)), (seed, agl_new, agl_old)
        gains.append(max(b - a for a, b in zip(agl_new, agl_old)))
    assert max(gains) >= 3.0, gains  # 0-13 m on these legs


def test_a_closed_shape_smooths_only_what_its_slots_rise_over_the_leaders_profile():
    """A follower's slots on a transit: the leader's climb (its profile, ``base``) and a 30 m rise
    of the follower's own floor over it. Only that rise is smoothed: away from it (farther than
    the window) the follower flies the leader's climb exactly, where the running maximum of
    the heights themselves lifts it ahead of the climb; it is never lower than its slots, and
    the rise it smooths bends no more than a box filter of the window's size allows."""
    import math
    from types import SimpleNamespace

    from fm2plan.flight.formation.geometry import smoothed_up

    cfg = SimpleNamespace(
        env=SimpleNamespace(cruise_speed_mps=20.0, max_accel_mps2=2.0), h=5.0, ceiling=math.inf
    )
    s = np.arange(0.0, 4000.0, cfg.h)
    base = 800.0 + 0.3 * np.clip(s - 1000.0, 0.0, 1000.0)  # the leader's climb, 30 %
    excess = np.where(np.abs(s - 3000.0) < 100.0, 30.0, 0.0)  # the follower's floor over it
    xyz = np.column_stack([s, np.zeros_like(s), base + excess])
    weight = np.ones_like(s)
    out = smoothed_up(xyz, weight, None, cfg, base=base)
    w = round(cfg.env.cruise_speed_mps**2 / cfg.env.max_accel_mps2 / cfg.h)
    size = 2 * w + 1
    assert np.all(out >= xyz[:, 2] - 1e-9)
    far = np.abs(s - 3000.0) > 100.0 + 2 * size * cfg.h
    np.testing.assert_allclose(out[far], base[far], atol=1e-9)
    bend = np.abs(np.diff(out - base, 2))
    assert bend.max() <= 1.01 * 30.0 / size, (bend.max(), 30.0 / size)
    # the heights' own running maximum (no base) lifts the follower ahead of the climb
    plain = smoothed_up(xyz, weight, None, cfg)
    climb = (s > 1000.0 - w * cfg.h) & (s < 1000.0)
    assert np.all(plain[climb] > base[climb] + 1.0)


@pytest.mark.parametrize("seed", range(3))
def test_the_lowest_gentle_profile_is_over_the_heights_gentle_and_lowest(seed):
    """A transit's heights over rough ground (random climbs and descents of up to 40 % and
    steps): the profile is never under them, and its knots are gentle (every second difference
    within the bend allowed) and the lowest such: every knot is held up by a sample its line
    rests on or by a second difference at its bound (no knot can come down alone), which the
    program's optimum must satisfy. The running maximum it replaces lifts
    the heights more."""
    from types import SimpleNamespace

    from fm2plan.flight.formation.geometry import KNOT_M, gentle_knots, lowest_gentle, smoothed_up

    rng = np.random.default_rng(seed)
    h = 2.5
    s = np.arange(0.0, 6000.0, h)
    slope = np.repeat(rng.uniform(-0.4, 0.4, 30), int(np.ceil(len(s) / 30)))[: len(s)]
    z = 1000.0 + np.cumsum(slope) * h + np.where(rng.random(len(s)) < 0.002, 40.0, 0.0)
    on = (s > 300.0) & (s < 5700.0)
    bend = 0.5 * 2.0 / 20.0**2
    out = lowest_gentle(z, on, h, bend)
    assert np.all(out >= z - 1e-9)
    np.testing.assert_array_equal(out[~on], z[~on])
    seg = z[on]
    u, y = gentle_knots(seg, h, bend)
    n, m = len(seg), len(u)
    H = (n - 1) * h / (m - 1)
    assert H <= KNOT_M + 1e-9 and np.allclose(np.diff(u), (n - 1) / (m - 1))
    np.testing.assert_allclose(out[on], np.maximum(seg, np.interp(np.arange(n), u, y)))
    bound = bend * H * H
    d2 = np.diff(y, 2)
    assert np.all(np.abs(d2) <= bound + 1e-6)
    # the line between two knots is over every sample between them
    line = np.interp(np.arange(n), u, y)
    assert np.all(line >= seg - 1e-6)
    touch = line <= seg + 1e-5  # the samples the line rests on
    for j in range(1, m - 1):
        # lowering knot j alone lowers the line on the samples between its neighbours, raises the
        # second difference centred on it and lowers its neighbours': one of them must be at a
        # bound (a sample it rests on, or a second difference at its limit)
        near = (np.arange(n) > u[j - 1]) & (np.arange(n) < u[j + 1])
        held = (
            bool(touch[near].any())
            or d2[j - 1] >= bound - 1e-6
            or (j >= 2 and d2[j - 2] <= -bound + 1e-6)
            or (j <= m - 3 and d2[j] <= -bound + 1e-6)
        )
        assert held, (j, y[j])
    cfg = SimpleNamespace(env=SimpleNamespace(cruise_speed_mps=20.0, max_accel_mps2=2.0), h=h, ceiling=np.inf)
    xyz = np.column_stack([s, np.zeros_like(s), z])
    plain = smoothed_up(xyz, on.astype(float), None, cfg)
    assert np.mean((out - z)[on]) < 0.5 * np.mean((plain - z)[on])


def _valley_transit():
    """A transit between two surveys (True samples, ``cfg.h`` apart): from a survey at 1,000 m
    a 40 m climb to a level at 1,040 m, then down into a canyon to a survey at 760 m."""
    fast = np.concatenate([np.zeros(20, bool), np.ones(600, bool), np.zeros(20, bool)])
    z = np.concatenate(
        [
            np.full(20, 1000.0),
            np.linspace(1000.0, 1040.0, 60),
            np.full(400, 1040.0),
            np.linspace(1040.0, 760.0, 140),
            np.full(20, 760.0),
        ]
    )
    return fast, z


def test_a_closed_shape_goes_down_a_canyon_closed_and_opens_over_its_last_height():
    """``transit_hold`` with the leader's heights: the shape is held (1) on every transit sample from
    which the leader still has more than twice ``height_agl_m`` to come down to the survey's
    height (brute force over the samples ahead), never less held than the distance fade
    alone, and opens only as the leader comes from twice ``height_agl_m`` over the survey's
    height to ``height_agl_m``; a climb under that at the other end (40 m) keeps the distance
    fade alone."""
    from types import SimpleNamespace

    from fm2plan.flight.formation import transit_hold

    cfg = SimpleNamespace(
        height_agl=60.0, h=5.0, env=SimpleNamespace(cruise_speed_mps=12.0, max_descent_mps=1.5)
    )
    fast, z = _valley_transit()
    plain, hold = transit_hold(fast, cfg), transit_hold(fast, cfg, z)
    assert np.all(hold >= plain - 1e-12) and np.all(hold[~fast] == 0.0)
    a, b = 20, 620
    mid = (a + b) // 2
    for k in range(mid, b):
        ahead = max(abs(z[j] - z[b]) for j in range(k, b))
        if ahead >= 2.0 * cfg.height_agl:
            assert hold[k] == 1.0, k
        else:
            assert hold[k] == pytest.approx(max(plain[k], max(0.0, ahead / cfg.height_agl - 1.0))), k
    opened = np.flatnonzero(hold[mid:b] < 1.0) + mid
    assert len(opened) and z[opened].max() - z[b] <= 2.0 * cfg.height_agl + 1e-9
    # the distance fade alone opened the shape over 960 m of the way down (2 · 60 m · 12 / 1.5)
    assert (plain[mid:b] < 1.0).sum() * cfg.h == pytest.approx(2 * 60.0 * 12.0 / 1.5, abs=2 * cfg.h)
    assert (hold[mid:b] < 1.0).sum() * cfg.h < 400.0
    np.testing.assert_array_equal(hold[a:mid], plain[a:mid])


def _spans(lead, on, k):
    from fm2plan.core.geometry import true_runs

    ((a, b),) = true_runs(on)
    mid = (a + b) // 2 if b < k else b
    spans = [(a, a + int(np.argmax(lead[a:mid])) + 1)]
    if b < k:
        spans.append((mid + int(np.argmax(lead[mid:b])), b))
    return spans


def _fill(w):
    """Each sample raised to the lower of the highest before and the highest after it (a loop)."""
    return np.array([min(w[: j + 1].max(), w[j:].max()) for j in range(len(w))])


def _copied(z, lead, f, min_dip):
    """The leader's dips (the filled profile less its own, a loop) that a follower with the
    filled heights ``f`` flies: deeper than ``min_dip``, its heights ``z`` nowhere over ``f``
    less the dip by more than ``min_dip``; the others zero."""
    dip = _fill(lead) - lead
    out = np.zeros_like(dip)
    j = 0
    while j < len(dip):
        if dip[j] <= 1e-9:
            j += 1
            continue
        e = j
        while e < len(dip) and dip[e] > 1e-9:
            e += 1
        if dip[j:e].max() > min_dip and all(z[i] <= f[i] - dip[i] + min_dip + 1e-6 for i in range(j, e)):
            out[j:e] = dip[j:e]
        j = e
    return out


@pytest.mark.parametrize("seed", range(6))
def test_a_follower_does_not_come_down_a_wall_to_climb_back_with_the_leader(seed):
    """``no_dips_to_top`` on random follower heights over a transit between two surveys: never
    lower than the heights, never over them with their dips filled; on the run's half nearer
    each survey, between it and the leader's highest point there, the heights with their dips
    filled (each sample under a higher one on each side: what it climbs it does not lose to
    climb again), less the leader's own dips that the follower can fly with it (deeper than
    ``min_dip_m``, its own heights over the filled profile less the dip by at most that: a
    loop over the definition), never under its heights; the
    rest of the samples as they were. With the leader climbing steadily out of a canyon the
    profile is without a dip; with the follower at the shape's level (the leader's heights
    and an offset) through a valley the leader comes down into and climbs out of, its heights
    are kept; a dip no deeper than ``min_dip_m`` is held over."""
    from fm2plan.flight.formation.geometry import even_rates, no_dips_to_top

    rng = np.random.default_rng(seed)
    k = 400
    on = np.zeros(k, bool)
    on[30:370] = True
    if seed % 2:
        on[370:] = True  # a return: the run goes on to the end (the landing)
    lead = np.cumsum(rng.normal(0.0, 3.0, k)) + 1000.0
    z = lead + rng.gamma(1.0, 40.0, k) * (rng.random(k) < 0.3)
    if seed >= 4:  # the follower at the shape's level, lifted by its own floors in places
        z = lead + 5.0 + rng.gamma(1.0, 40.0, k) * (rng.random(k) < 0.005)
    min_dip = 10.0 if seed % 3 else 0.0
    out = no_dips_to_top(z, lead, on, even=False, min_dip_m=min_dip)
    assert np.all(out >= z)
    spans = _spans(lead, on, k)
    touched = np.zeros(k, bool)
    copied = 0
    for lo, hi in spans:
        touched[lo:hi] = True
        f = _fill(z[lo:hi])
        dip = _copied(z[lo:hi], lead[lo:hi], f, min_dip)
        copied += int((dip > 0).sum())
        np.testing.assert_allclose(out[lo:hi], np.maximum(z[lo:hi], f - dip), rtol=0, atol=1e-9)
        assert np.all(out[lo:hi] <= f + 1e-9)
    np.testing.assert_array_equal(out[~touched], z[~touched])
    # as flown, each span's filled climb and descent evened (test below), then the leader's
    # dips the follower flies whole taken off
    flown = no_dips_to_top(z, lead, on, min_dip_m=min_dip)
    for lo, hi in spans:
        evened = even_rates(_fill(z[lo:hi]), lead[lo:hi])
        dip = _copied(z[lo:hi], lead[lo:hi], evened, min_dip)
        np.testing.assert_allclose(flown[lo:hi], np.maximum(z[lo:hi], evened - dip), rtol=0, atol=1e-9)
    np.testing.assert_array_equal(flown[~touched], z[~touched])
    if seed >= 4:
        assert copied > 0  # the leader's valleys flown with it

    # out of a canyon: the leader climbing steadily to its top on each half, the follower's
    # heights over it with dips of its own (a rim, then the wall)
    steady = np.concatenate([np.linspace(1000.0, 1400.0, k // 2), np.linspace(1400.0, 1000.0, k - k // 2)])
    zc = steady + rng.gamma(1.0, 60.0, k) * (rng.random(k) < 0.3)
    oc = no_dips_to_top(zc, steady, on, even=False)
    for lo, hi in _spans(steady, on, k):
        w = oc[lo:hi]
        top = int(np.argmax(w))
        assert np.all(np.diff(w[: top + 1]) >= 0.0) and np.all(np.diff(w[top:]) <= 0.0)
        np.testing.assert_array_equal(w, _fill(zc[lo:hi]))
    # a valley on a site's transit: the follower at the shape's level flies it with the leader,
    # unless the valley is no deeper than min_dip_m
    level = lead + 12.5
    np.testing.assert_allclose(no_dips_to_top(level, lead, on, even=False), level, rtol=0, atol=1e-9)
    held = no_dips_to_top(level, lead, on, even=False, min_dip_m=1e6)
    for lo, hi in spans:
        np.testing.assert_allclose(held[lo:hi], _fill(level[lo:hi]), rtol=0, atol=1e-9)


def test_out_of_a_canyon_a_follower_on_the_rim_waits_there_for_the_leader(tmp_path):
    """A pyramid flown from a site 2 km from canyon zones (no ceiling): on every transit and
    return row, from the survey to the leader's highest row (the return) or from it to the
    survey (the transit), no follower comes down more than half ``height_agl_m`` that it then
    climbs again, beyond what the leader itself comes down there to climb again (a valley on
    the leg, which the followers fly with it). The survey ends with the leader already
    climbing out, a follower's slot on the rim: it waits there (the transit's samples with the
    survey's next to them where the leader flies over the height asked), where it once came
    down the wall 166 m at its descent rate while the formation waited, then climbed back with
    the leader; the independent checker passes."""
    y = canyon_from_site(tmp_path)
    out = tmp_path / "out"
    r = runner.invoke(app, ["run", str(y), "--out", str(out), "-q", "--workers", "1"])
    assert r.exit_code == 0, r.output
    assert check_run(y, out)["violations"] == []
    h = yaml.safe_load(y.read_text())["flight"]["height_agl_m"]
    lead = read_rows(out / "leader.csv")
    followers = sorted(out.glob("follower-*.csv"))
    assert len(followers) == 4
    legs = 0
    for f in followers:
        z = read_rows(f)["alt_m"]
        for k in np.unique(lead["sortie"]):
            for ph in ("transit", "return"):
                rows = np.flatnonzero((lead["sortie"] == k) & (lead["phase"] == ph))
                if len(rows) < 3:
                    continue
                top = int(np.argmax(lead["alt_m"][rows]))
                span = rows[: top + 1] if ph == "return" else rows[top:]
                w, lw = z[span], lead["alt_m"][span]
                # what it comes down to climb again, beyond the leader's own dip there
                assert np.max((_fill(w) - w) - (_fill(lw) - lw)) <= 0.5 * h, (f.name, k, ph)
                legs += 1
    assert legs >= 8 * len(followers)


@pytest.mark.parametrize("seed", range(8))
def test_a_followers_climb_and_descent_on_a_fade_are_spread_evenly(seed):
    """``even_rates`` on random dip-free profiles against a loop over its definition: the
    same ends, never lower; after the top each sample falls at most the larger of a rate and
    the leader's own descent into it (before the top: the mirror, its climb), the rate the
    least with which the loop reaches the last sample without going under the profile (found
    by bisection over the loop); each raised sample is its neighbour less that allowance (the
    lowest such profile). Odd seeds give no leader (the rate alone, brute force over the
    samples); even ones a leader that comes down a wall, level before and after it."""
    from fm2plan.flight.formation.geometry import even_rates

    rng = np.random.default_rng(seed)
    n = int(rng.integers(20, 200))
    top = int(rng.integers(0, n))
    up = 1000.0 + np.cumsum(rng.gamma(0.5, 8.0, top + 1))  # rising to the top (sample `top`)
    down = up[-1] - np.cumsum(rng.gamma(0.5, 8.0, n - top - 1))  # then falling
    w = np.concatenate([up, down])
    lead = None
    if seed % 2 == 0:
        steps = np.zeros(n)
        wall = rng.integers(0, n, size=2)
        steps[min(wall) : max(wall) + 1] = rng.gamma(2.0, 6.0, max(wall) - min(wall) + 1)
        lead = 900.0 - np.cumsum(steps) * rng.choice([-1.0, 1.0])
    out = even_rates(w, lead)
    assert out[0] == w[0] and out[-1] == w[-1] and np.all(out >= w)
    t = int(np.argmax(w))
    lz = np.zeros(n) if lead is None else lead
    for lo, hi, sign in ((t, n, 1.0), (0, t + 1, -1.0)):
        seg = w[lo:hi] if sign > 0 else w[lo:hi][::-1]
        lseg = lz[lo:hi] if sign > 0 else lz[lo:hi][::-1]
        got = out[lo:hi] if sign > 0 else out[lo:hi][::-1]
        if len(seg) < 2:
            continue
        free = [max(lseg[i - 1] - lseg[i], 0.0) for i in range(1, len(seg))]

        def loop(rate, seg=seg, free=free):
            ref = seg.copy()
            for i in range(1, len(seg)):
                ref[i] = max(seg[i], ref[i - 1] - max(rate, free[i - 1]))
            return ref

        rate = max((seg[i] - seg[-1]) / (len(seg) - 1 - i) for i in range(len(seg) - 1))
        if lead is not None:
            lo_r, hi_r = 0.0, rate
            for _ in range(80):
                mid = 0.5 * (lo_r + hi_r)
                lo_r, hi_r = (lo_r, mid) if loop(mid)[-1] <= seg[-1] + 1e-9 else (mid, hi_r)
            rate = hi_r
        ref = loop(rate)
        ref[-1] = seg[-1]
        np.testing.assert_allclose(got, ref, atol=1e-6)
        allowed = -np.maximum(rate, np.asarray(free)) - 1e-6
        assert np.all(np.diff(got)[:-1] >= allowed[:-1])


def test_without_a_ceiling_the_lowest_fast_leg_aims_over_the_ground_below_each_uav(tmp_path, monkeypatch):
    """Without a ceiling the lowest of the fastest legs aims at the height asked over the ground
    right below each UAV, where it aimed over the highest ground of the cells its segments
    cross, a margin above (as its floor, and as it still does under a ceiling): on four rugged
    legs from a site 6 km away it is as fast, every UAV flies no higher over its own ground, and
    some lower (up to 2 m on these legs, a point every 7 m; the planner's legs have one a cell,
    and a mission's transits come down by more: the test below)."""
    gains = []
    for seed in (3, 5, 11, 14):
        runs, level = _both_aims(tmp_path, monkeypatch, seed, "none", 6.0, _cells_aim())
        assert level.ceiling_agl_m is None
        (t_new, agl_new), (t_old, agl_old) = runs
        assert t_new <= t_old * 1.005 + 1.0, (seed, t_new, t_old)
        assert all(a <= b + 0.5 for a, b in zip(agl_new, agl_old)), (seed, agl_new, agl_old)
        gains.append(max(b - a for a, b in zip(agl_new, agl_old)))
    assert max(gains) >= 1.5, gains


def _cells_aim():
    """A stand-in for TransitLevel.slot_levels with the aim of before: over the cells' highest
    ground (what it still is under a ceiling)."""
    from dataclasses import replace

    from fm2plan.flight.transit import TransitLevel

    levels = TransitLevel.slot_levels

    def cells(self, xy, terrain, below=False):
        floor, top, _ = levels(self, xy, terrain)
        return floor, top, levels(replace(self, ceiling_agl_m=1e9), xy, terrain)[2]

    return cells


def test_a_site_missions_transits_fly_nearer_the_height_asked_as_fast(tmp_path, monkeypatch):
    """A mountain mission 6 km from its site with no ceiling, planned with the aim over the
    ground below each UAV and with the aim of before (over the cells' highest ground, and of
    the legs as fast as the fastest the lowest within 0.5 %, where now within 1 %): the
    independent checker passes, and every UAV's median height over its ground on all its
    airborne rows is within 10 % of the height asked; on the leader's rows the transits and
    returns take no longer (within 1 %) and fly lower over the ground (median over their rows,
    at least 3 m: 72.6 m before, 67.8 m now, for 60 m asked; the transits out 82.5 and 70.8 m)."""
    import fm2plan.flight.time_model as TM
    from fm2plan.flight.transit import TransitLevel

    y = make_mountain(
        tmp_path,
        5,
        request="none",
        launch_km=6.0,
        endurance_s=1800.0,
        pattern="pos",
        formats=("geojson", "csv"),
    )
    runs = {}
    for name in ("below", "cells"):
        with monkeypatch.context() as mp:
            if name == "cells":  # and of the legs as fast, the lowest within 0.5 %
                mp.setattr(TransitLevel, "slot_levels", _cells_aim())
                mp.setattr(TM, "TIE_SHARE", 0.005)
            out = tmp_path / name
            r = runner.invoke(app, ["run", str(y), "--out", str(out), "-q", "--workers", "1"])
            assert r.exit_code == 0, r.output
        lead = read_rows(out / "leader.csv")
        crs = json.loads((out / "report.json").read_text())["crs"]
        agl = lead["alt_m"] - Surface(load_mission(y).terrain, crs)(lead["x_m"], lead["y_m"])
        legs = np.isin(lead["phase"], ("transit", "return"))
        runs[name] = (_transit_s(lead), float(np.median(agl[legs])))
    checked = check_run(y, tmp_path / "below")
    assert checked["violations"] == []
    # every UAV's median height over its ground on all its airborne rows within 10 % of the
    # height asked (the followers were at 77-79 m while they held their height over the
    # leader's valleys: no_dips_to_top)
    h = load_mission(y).flight.height_agl_m
    for name, med in _medians(checked).items():
        assert abs(med / h - 1.0) <= 0.1, (name, med)
    (t_new, agl_new), (t_old, agl_old) = runs["below"], runs["cells"]
    assert t_new <= 1.01 * t_old, (t_new, t_old)
    assert agl_new <= agl_old - 3.0, (agl_new, agl_old)


def test_under_a_ceiling_the_legs_take_the_aim_over_the_ground_below_where_it_is_as_fast(
    tmp_path, monkeypatch
):
    """A rugged mission 2 km from its site under a 120 m ceiling (the generator's seed 3),
    planned with both aims offered to the lowest fast leg under a ceiling (over the cells'
    highest ground, and over the ground right below each UAV, each timed with the formation)
    and with the first one only, as before: the independent checker passes; every UAV's median
    height over its ground on all its airborne rows is within 10 % of the height asked (the
    leader's was 66.1 m for 60 m asked, the checker's limit 66; now 65.4 m); the transits and
    returns take no longer (within 1 %: 2,642 s against 2,643 s) and the leader flies them
    lower (median over their rows: 72.4 m against 73.0 m)."""
    from fm2plan.flight.transit import TransitLevel

    levels = TransitLevel.slot_levels

    def cells_only(self, xy, terrain, below=False):  # the one aim of before under a ceiling
        return levels(self, xy, terrain)

    y = make_mountain(
        tmp_path,
        3,
        request="120",
        launch_km=2.0,
        endurance_s=1800.0,
        pattern="pos",
        formats=("geojson", "csv"),
    )
    mission = load_mission(y)
    h = mission.flight.height_agl_m
    runs = {}
    for name in ("both", "cells"):
        with monkeypatch.context() as mp:
            if name == "cells":
                mp.setattr(TransitLevel, "slot_levels", cells_only)
            out = tmp_path / name
            r = runner.invoke(app, ["run", str(y), "--out", str(out), "-q", "--workers", "1"])
            assert r.exit_code == 0, r.output
        crs = json.loads((out / "report.json").read_text())["crs"]
        lead = read_rows(out / "leader.csv")
        legs = np.isin(lead["phase"], ("transit", "return"))
        agl = lead["alt_m"] - Surface(mission.terrain, crs)(lead["x_m"], lead["y_m"])
        runs[name] = (_transit_s(lead), float(np.median(agl[legs])), check_run(y, out))
    assert runs["both"][2]["violations"] == []
    (t_new, agl_new, meds), (t_old, agl_old, meds_old) = (
        (t, a, _medians(checked)) for t, a, checked in (runs["both"], runs["cells"])
    )
    assert all(abs(v / h - 1.0) <= 0.1 for v in meds.values()), meds
    assert max(meds_old.values()) > 1.1 * h, meds_old  # the case: the leader over the limit before
    assert t_new <= 1.01 * t_old, (t_new, t_old)
    assert agl_new < agl_old, (agl_new, agl_old)


@pytest.mark.parametrize(
    "seed,request_,km,endurance",
    [(52, "none", 5.6, 2400.0), (1, "150", 4.7, 1800.0)],
    ids=["no-ceiling", "150m"],
)
def test_a_leader_alone_from_a_far_site_flies_its_legs_at_the_height_asked(
    tmp_path, seed, request_, km, endurance
):
    """A multirotor alone from a site 5-6 km across a canyon's plateau (the random far-site
    missions that found it): of the transit options as fast as the fastest, the one nearest
    the height asked over the ground is flown. The lowest was, before: a level at the
    plateau's highest ground plus ``min_agl_m`` and the margin, 45 m over it for 60 m asked,
    and the leader's median over all its airborne rows was 47.8 m (68.6 m for 80 m under a
    150 m ceiling); now within 10 % of the height asked, the independent checker clean and
    every sortie's transit and return within the issue's budget."""
    y = make_mountain(
        tmp_path,
        seed,
        kind="canyon",
        shape="leader-only",
        request=request_,
        launch_km=km,
        endurance_s=endurance,
        pattern="pos",
        formats=("geojson", "csv"),
    )
    out = tmp_path / "out"
    r = runner.invoke(app, ["run", str(y), "--out", str(out), "-q", "--workers", "1"])
    assert r.exit_code == 0, r.output
    checked = check_run(y, out)
    assert checked["violations"] == []
    mission = load_mission(y)
    med = _medians(checked)["leader"]
    assert abs(med / mission.flight.height_agl_m - 1.0) <= 0.1, med
    assert_transit_budget(read_rows(out / "leader.csv"), mission.envelope.max_speed_mps)
