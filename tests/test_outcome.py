"""POS(t), its limits, the times and the posterior (fm2plan.coverage.outcome)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fm2plan.core.model import Grid
from fm2plan.coverage.outcome import posterior, search_outcome
from fm2plan.coverage.pod import pass_events
from fm2plan.coverage.sensors import SwathSensor
from tests.test_pod import _lanes


def _normal(g, sigma, cx, cy):
    X, Y = g.mesh() if hasattr(g, "mesh") else np.meshgrid(g.xs, g.ys, indexing="ij")
    d = np.exp(-((X - cx) ** 2 + (Y - cy) ** 2) / (2 * sigma**2)) / (2 * math.pi * sigma**2)
    return d * g.cell**2


def test_lawnmower_over_a_normal_against_the_limits_and_the_mass_off_the_grid():
    g = Grid("EPSG:32633", 0.0, 0.0, 20.0, 150, 150)
    sigma = 400.0
    prob = _normal(g, sigma, 1500.0, 1500.0)
    off = 1.0 - prob.sum()  # the tails beyond the grid
    w = 100.0
    tr = _lanes(np.arange(50.0, 3000.0, w), 0.0, 2980.0, 60.0)
    ev = pass_events([tr], SwathSensor(w), g, np.zeros(g.shape))
    out = search_outcome(ev, prob, g.cell**2, [tr], w, poa_outside_grid=off)
    # the plan never beats the limit; the lawnmower covers everything, so it ends at the grid mass
    assert np.all(out.pos <= out.limit_definite + 1e-6)  # + the footprint at the first row
    assert np.all(out.limit_stone <= out.limit_definite + 1e-9)
    assert out.final_pos == pytest.approx(prob.sum(), rel=1e-9)
    assert out.poa_outside_grid == pytest.approx(off)
    # a lawnmower from one edge is far from the limit early on
    assert out.eta(0.25) < 0.6
    s = out.summary()
    assert s["t50_s"] is not None and s["t50_s"] >= s["limit_t50_s"]
    # E[T] = ∫(1 - POS) dt, checked by a plain Riemann sum on a finer resampling
    tt = np.linspace(out.t_s[0], out.t_s[-1], 20001)
    assert out.expected_time_s == pytest.approx(np.mean(1 - ev.pos_at(prob, tt)) * tt[-1], rel=2e-3)


def test_half_the_probability_off_the_grid_halves_the_pos():
    g = Grid("EPSG:32633", 0.0, 0.0, 20.0, 100, 100)
    prob = np.full(g.shape, 0.5 / (100 * 100))
    w = 100.0
    tr = _lanes(np.arange(50.0, 2000.0, w), -10.0, 2010.0, 60.0)
    ev = pass_events([tr], SwathSensor(w), g, np.zeros(g.shape))
    out = search_outcome(ev, prob, g.cell**2, [tr], w, poa_outside_grid=0.5)
    assert out.final_pos == pytest.approx(0.5, abs=1e-9)


def test_posterior_conserves_mass_and_reduces_only_under_the_swaths():
    rng = np.random.default_rng(0)
    prob = rng.random((30, 40))
    prob *= 0.8 / prob.sum()
    pod = np.zeros_like(prob)
    pod[5:10, :] = 0.9
    post, found = posterior(prob, pod, poa_outside_grid=0.2)
    assert found == pytest.approx((prob * pod).sum())
    # renormalised: the grid's posterior plus the outside share is 1
    assert post.sum() + 0.2 / (1 - found) == pytest.approx(1.0)
    ratio = post / prob
    assert np.allclose(ratio[pod == 0], 1 / (1 - found))
    assert np.allclose(ratio[pod > 0], 0.1 / (1 - found))
