"""Dubins paths: every word reaches the goal pose exactly, never turns tighter than the radius,
and the shortest matches the analytic lengths of simple cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fm2plan.numerics import dubins


def _check(start, goal, radius):
    word, lengths = dubins.shortest(start, goal, radius)
    p = dubins.sample(start, word, lengths, radius, 0.5)
    assert math.hypot(p[-1, 0] - goal[0], p[-1, 1] - goal[1]) < 1e-6
    assert abs((p[-1, 2] - goal[2] + math.pi) % (2 * math.pi) - math.pi) < 1e-9
    # the sampled curve: consecutive points 0.5 m apart along it, heading change <= 0.5 / R
    step = np.hypot(*np.diff(p[:, :2], axis=0).T)
    assert step.max() <= 0.5 + 1e-9
    dpsi = np.abs(np.diff(np.unwrap(p[:, 2])))
    assert dpsi.max() <= 0.5 / radius + 1e-9
    assert sum(lengths) >= math.hypot(goal[0] - start[0], goal[1] - start[1]) - 1e-9
    return word, sum(lengths)


def test_random_poses_are_reached_within_the_radius():
    rng = np.random.default_rng(5)
    for _ in range(300):
        start = (*rng.uniform(-300, 300, 2), rng.uniform(-4, 4))
        goal = (*rng.uniform(-300, 300, 2), rng.uniform(-4, 4))
        _check(start, goal, rng.uniform(10.0, 150.0))


@pytest.mark.parametrize("radius", [20.0, 75.0])
def test_analytic_lengths(radius):
    # straight ahead: the segment itself
    assert _check((0, 0, 0), (500, 0, 0), radius)[1] == pytest.approx(500.0)
    # a U-turn onto a lane 2R away: half a circle
    assert _check((0, 0, 0), (0, 2 * radius, math.pi), radius)[1] == pytest.approx(math.pi * radius)
    # a U-turn onto a lane R away (narrower than the turn): the bulb RLR, computed from the circles'
    # geometry: the right-turn circles of start and goal are centred at (0, -R) and (0, 2R), 3R
    # apart; the middle (left) circle touches both, so its centre makes an isosceles triangle of
    # sides 2R, 2R, 3R with base angle acos(3/4). The end arcs turn by that angle each, the middle
    # arc the long way round, pi + 2 acos(3/4).
    word, length = _check((0, 0, 0), (0, radius, math.pi), radius)
    assert word == "RLR"
    ang = math.acos(0.75)
    assert length == pytest.approx(radius * (math.pi + 4 * ang), rel=1e-9)


def test_every_word_reaches_the_goal_and_the_first_is_the_shortest():
    """``words`` lists the ways round a forbidden patch: each one reaches the goal pose exactly
    within the radius, they come shortest first, and there are at least the four CSC words when
    the poses are more than 4 R apart (Shkel & Lumelsky: all four exist then)."""
    rng = np.random.default_rng(22)
    for _ in range(200):
        start = (*rng.uniform(-400, 400, 2), rng.uniform(-4, 4))
        goal = (*rng.uniform(-400, 400, 2), rng.uniform(-4, 4))
        radius = float(rng.uniform(10.0, 80.0))
        ways = dubins.words(start, goal, radius)
        assert ways[0] == dubins.shortest(start, goal, radius)
        total = [sum(lengths) for _, lengths in ways]
        assert total == sorted(total)
        if math.hypot(goal[0] - start[0], goal[1] - start[1]) > 4.0 * radius:
            assert {"LSL", "RSR", "LSR", "RSL"} <= {w for w, _ in ways}
        for word, lengths in ways:
            p = dubins.sample(start, word, lengths, radius, 0.5)
            assert math.hypot(p[-1, 0] - goal[0], p[-1, 1] - goal[1]) < 1e-6, word
            assert abs((p[-1, 2] - goal[2] + math.pi) % (2 * math.pi) - math.pi) < 1e-9, word
            assert np.abs(np.diff(np.unwrap(p[:, 2]))).max() <= 0.5 / radius + 1e-9
