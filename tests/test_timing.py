"""Timing within the vehicle envelope: analytic profiles, toppra on the same path, invariants.

References: the trapezoidal rest-to-rest profile and the centripetal limit ``v = sqrt(a R)`` on a
circle (analytic), the ``toppra`` package (TOPP-RA) on paths where its per-axis bounds equal our
per-UAV norms (each UAV on a straight line), and an independent finite-difference checker of the
returned times (``tests/checkers.envelope_violations``).
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from fm2plan.core.envelope import Envelope
from fm2plan.errors import InfeasibleError
from fm2plan.numerics.timing import PLAN_MARGIN, time_optimal

from .checkers import envelope_violations

ENV = Envelope(
    max_speed_mps=10.0, cruise_speed_mps=10.0, max_climb_mps=3.0, max_descent_mps=1.5, max_accel_mps2=2.0
)


def _line(L: float, n: int) -> np.ndarray:
    p = np.zeros((1, n, 3))
    p[0, :, 0] = np.linspace(0.0, L, n)
    return p


def test_straight_line_is_the_trapezoid():
    t = time_optimal(_line(1000.0, 4001), ENV, margin=1.0)
    v, a = ENV.max_speed_mps, ENV.max_accel_mps2
    assert t[-1] == pytest.approx(1000.0 / v + v / a, rel=0.005)
    assert envelope_violations(t, _line(1000.0, 4001)[0], ENV) == []


def test_margin_keeps_every_limit_below_the_hard_one():
    p = _line(500.0, 1001)
    t = time_optimal(p, ENV)
    v = np.diff(p[0, :, 0]) / np.diff(t)
    assert v.max() == pytest.approx(PLAN_MARGIN * ENV.max_speed_mps, rel=1e-9)


@pytest.mark.parametrize("radius", [15.0, 40.0])
def test_circle_speed_is_the_centripetal_limit(radius):
    th = np.linspace(0.0, 6.0 * math.pi, 6000)
    p = np.zeros((1, th.size, 3))
    p[0, :, 0] = radius * np.cos(th)
    p[0, :, 1] = radius * np.sin(th)
    t = time_optimal(p, ENV, margin=1.0)
    speed = np.linalg.norm(np.diff(p[0], axis=0), axis=1) / np.diff(t)
    expect = min(math.sqrt(ENV.max_accel_mps2 * radius), ENV.max_speed_mps)
    # on a circle the tangential acceleration left vanishes as v -> sqrt(a R): the speed
    # approaches the limit from below and holds it through the middle loop
    mid = speed[th.size // 2 - 100 : th.size // 2 + 100]
    np.testing.assert_allclose(mid, expect, rtol=0.02)
    assert speed.max() <= expect * (1 + 1e-6)
    assert envelope_violations(t, p[0], ENV) == []


def test_matches_toppra_on_the_same_path():
    toppra = pytest.importorskip("toppra")
    from toppra import algorithm, constraint

    ss = np.linspace(0.0, 1.0, 2001)
    # three UAVs, each on its own straight line, progressing non-uniformly on the common
    # parameter: toppra's per-axis bounds are then exactly our per-UAV speed/acceleration norms
    q = np.column_stack([400 * ss, 400 * ss + 60 * np.sin(2 * math.pi * ss), 300 * ss**2 + 100 * ss])
    vmax, amax = ENV.max_speed_mps, ENV.max_accel_mps2
    path = toppra.SplineInterpolator(ss, q)
    pcv = constraint.JointVelocityConstraint(np.tile([-vmax, vmax], (3, 1)))
    pca = constraint.JointAccelerationConstraint(np.tile([-amax, amax], (3, 1)))
    ref = (
        algorithm.TOPPRA(
            [pcv, pca], path, gridpoints=np.linspace(0, 1, 1001), parametrizer="ParametrizeConstAccel"
        )
        .compute_trajectory(0, 0)
        .duration
    )
    P = np.zeros((3, ss.size, 3))
    P[0, :, 0], P[1, :, 1], P[2, :, 0] = q[:, 0], q[:, 1], q[:, 2]
    P[2, :, 1] = 500.0
    env = Envelope(
        max_speed_mps=vmax,
        cruise_speed_mps=vmax,
        max_accel_mps2=amax,
        max_climb_mps=100.0,
        max_descent_mps=100.0,
    )
    t = time_optimal(P, env, margin=1.0)
    print(f"toppra {ref:.2f} s, ours {t[-1]:.2f} s")
    assert t[-1] == pytest.approx(ref, rel=0.02)
    for u in range(3):
        assert envelope_violations(t, P[u], env) == []


@pytest.mark.parametrize("seed", range(6))
def test_random_formations_keep_every_limit(seed):
    # wiggly 3D geometry whose UAVs' steps differ a lot (the case the pair limit is not monotone)
    rng = np.random.default_rng(seed)
    K = 1500
    s = np.linspace(0.0, 1.0, K)
    P = np.zeros((4, K, 3))
    for u in range(4):
        for a in range(3):
            c = rng.normal(size=5) * (40.0 if a < 2 else 15.0)
            P[u, :, a] = 300.0 * s * (a == 0) + sum(
                c[k] * np.sin((k + 1) * math.pi * s + u) for k in range(5)
            )
    P[:, :, 2] += 100.0
    leader_cap = np.where(rng.uniform(size=K - 1) < 0.1, 3.0, np.inf)
    t = time_optimal(P, ENV, leader_cap=leader_cap)
    assert np.all(np.diff(t) > 0)
    for u in range(4):
        assert envelope_violations(t, P[u], ENV) == [], u
    lead = np.linalg.norm(np.diff(P[0], axis=0), axis=1) / np.diff(t)
    assert np.all(lead[np.isfinite(leader_cap)] <= 3.0 + 1e-9)
    # starts and ends at rest: the first and last segments within one segment's acceleration
    for u in range(4):
        v = np.linalg.norm(np.diff(P[u], axis=0), axis=1) / np.diff(t)
        assert v[0] <= ENV.max_accel_mps2 * (t[1] - t[0]) * (1 + 1e-9)
        assert v[-1] <= ENV.max_accel_mps2 * (t[-1] - t[-2]) * (1 + 1e-9)


def test_fixed_wing_band_and_errors():
    fw = Envelope(
        vehicle="fixed-wing",
        max_speed_mps=16.0,
        cruise_speed_mps=14.0,
        max_climb_mps=5.0,
        max_descent_mps=5.0,
        max_accel_mps2=2.5,
        min_speed_mps=10.0,
        max_bank_deg=30.0,
    )
    # a wide circle: flown within the band and the bank limit
    th = np.linspace(0.0, 2.0 * math.pi, 2000)
    p = np.zeros((1, th.size, 3))
    p[0, :, 0], p[0, :, 1] = 200.0 * np.cos(th), 200.0 * np.sin(th)
    t = time_optimal(p, fw)
    assert envelope_violations(t, p[0], fw) == []
    # a follower holding still: a fixed-wing cannot
    q = np.concatenate([p, p[:, :1].repeat(th.size, axis=1) + [0.0, 300.0, 0.0]])
    with pytest.raises(InfeasibleError, match="cannot hold still"):
        time_optimal(q, fw)
    # a follower that must fly twice as far as the leader: outside the 16/10 band
    q = np.concatenate([p, 2.0 * p + [0.0, 0.0, 50.0]])
    with pytest.raises(InfeasibleError, match="band|as far"):
        time_optimal(q, fw)
    # a hairpin tighter than the turn radius at minimum speed
    th = np.linspace(0.0, math.pi, 200)
    p = np.zeros((1, th.size, 3))
    p[0, :, 0], p[0, :, 1] = 10.0 * np.cos(th), 10.0 * np.sin(th)
    with pytest.raises(InfeasibleError, match="turn") as e:
        time_optimal(p, fw)
    # it names the UAV, where it is (a point of the hairpin) and the radius the limits allow
    m = re.search(r"turn of the leader at \((-?\d+), (-?\d+)\) m \(sample \d+\)", str(e.value))
    assert m, str(e.value)
    assert math.hypot(float(m.group(1)), float(m.group(2))) == pytest.approx(10.0, abs=1.0)
    r = re.search(r"tighter than the (\d+) m radius", str(e.value))
    assert r and float(r.group(1)) >= fw.min_speed_mps**2 / fw.max_lateral_accel_mps2 - 0.5, str(e.value)
    assert "max_bank_deg 30 " in str(e.value) and "min_speed_mps 10 " in str(e.value), str(e.value)


@pytest.mark.parametrize("roll_share", [1.15, 1.3, 1.5, 1.6, 1.8, 2.0, 2.5, 3.0])
def test_a_take_off_roll_long_enough_for_the_minimum_speed_is_flown(roll_share):
    """A fixed-wing rolls from rest on the ground and lifts off at its minimum speed onto
    airborne steps a little longer than the roll's (its climb-out's samples): feasible whenever
    the roll is longer than the distance full acceleration needs, v_min² / (2 a). The rates of
    one step were taken for the same speed on the next, longer one, so a roll of 1.5 times that
    distance (the planner's) was refused at lift-off, where 1.3 and 1.6 times it were not."""
    fw = Envelope(
        vehicle="fixed-wing",
        max_speed_mps=22.0,
        cruise_speed_mps=16.0,
        max_climb_mps=5.0,
        max_descent_mps=5.0,
        max_accel_mps2=2.5,
        min_speed_mps=12.0,
        max_bank_deg=30.0,
    )
    m = fw.scaled(PLAN_MARGIN)
    need = m.min_speed_mps**2 / (2.0 * m.max_accel_mps2)
    roll = roll_share * need
    n_roll = max(1, round(roll / 6.86))
    steps = np.concatenate([np.full(n_roll, roll / n_roll), np.full(40, 7.44)])
    p = np.zeros((1, len(steps) + 1, 3))
    p[0, 1:, 0] = np.cumsum(steps)
    ground = np.zeros((1, len(steps)), bool)
    ground[0, :n_roll] = True
    t = time_optimal(p, fw, on_ground=ground, rest_start=True, rest_end=False)
    v = steps / np.diff(t)
    assert v[n_roll:].min() >= m.min_speed_mps * (1 - 1e-9)  # airborne at the minimum speed
    assert np.all(np.diff(v[: n_roll + 3]) >= -1e-9)  # no slowing down before lift-off
    # speed, acceleration (the minimum speed is checked above: on the ground there is none)
    bad = [x for x in envelope_violations(t, p[0], fw) if not x.startswith("horizontal speed")]
    assert bad == []
