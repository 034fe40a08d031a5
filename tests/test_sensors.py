"""The coverage seams: sensors (swath width, lane spacing, detection law) and patterns."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fm2plan.coverage.patterns import PATTERNS, ZigzagPattern, pattern_for
from fm2plan.coverage.patterns.zigzag import zigzag
from fm2plan.coverage.sensors import FootprintSensor, SwathSensor, lane_spacing_of, sensor_for
from fm2plan.coverage.zones import skeleton
from fm2plan.mission import parse_mission
from tests.test_zigzag import CASES, GRID

BASE = {
    "name": "s",
    "terrain": {"flat": 0.0},
    "probability": {
        "gaussians": {"crs": "EPSG:4326", "components": [{"mean": [10.0, 45.0], "sigma_m": [300, 200]}]}
    },
}


@pytest.mark.parametrize("h, fov, overlap", [(60.0, 84.0, 0.2), (120.0, 30.0, 0.0), (35.0, 120.0, 0.5)])
def test_footprint_sensor_against_the_pinhole_formula(h, fov, overlap):
    s = FootprintSensor(fov_deg=fov, overlap=overlap)
    # half the footprint subtends half the field of view at the camera
    half = h * math.tan(math.radians(fov / 2))
    assert s.swath_m(h) == pytest.approx(2 * half, rel=1e-12)
    assert s.lane_spacing_m(h) == pytest.approx(2 * half * (1 - overlap), rel=1e-12)
    pod = s.pod(np.array([0.0, half * 0.999, half * 1.001, -half * 0.5]), h)
    assert pod.tolist() == [1.0, 1.0, 0.0, 1.0]


def test_swath_sensor_is_the_definite_range_of_its_width():
    s = SwathSensor(width_m=150.0)
    assert s.swath_m(10.0) == s.lane_spacing_m(500.0) == 150.0
    assert s.pod(np.array([74.9, 75.0, 75.1]), 60.0).tolist() == [1.0, 1.0, 0.0]


@pytest.mark.parametrize(
    "coverage",
    [{"lane_spacing_m": 90.0}, {"sensor": {"fov_deg": 70.0}}, {"sensor": {"fov_deg": 50.0, "overlap": 0.35}}],
)
def test_the_missions_lane_spacing_comes_from_its_sensor(tmp_path, coverage):
    m = parse_mission({**BASE, "coverage": coverage, "flight": {"height_agl_m": 80.0}}, tmp_path)
    if "sensor" in coverage:
        fov, overlap = coverage["sensor"]["fov_deg"], coverage["sensor"].get("overlap", 0.2)
        want = 2 * 80.0 * math.tan(math.radians(fov / 2)) * (1 - overlap)
    else:
        want = coverage["lane_spacing_m"]
    assert lane_spacing_of(m) == pytest.approx(want, rel=1e-12)
    assert sensor_for(m).lane_spacing_m(80.0) == lane_spacing_of(m)


def test_the_old_key_of_the_lane_spacing_is_read_with_a_warning(tmp_path, caplog):
    import logging

    with caplog.at_level(logging.WARNING, logger="fm2plan.mission.load"):
        m = parse_mission({**BASE, "coverage": {"spacing_m": 90.0}}, tmp_path)
    assert lane_spacing_of(m) == 90.0
    assert "coverage.spacing_m: deprecated, use coverage.lane_spacing_m" in caplog.text
    with pytest.raises(Exception, match=r"exactly one of lane_spacing_m \| spacing_m \(got both"):
        parse_mission({**BASE, "coverage": {"spacing_m": 90.0, "lane_spacing_m": 80.0}}, tmp_path)


def test_zigzag_pattern_is_the_zigzag_stage():
    m, mass, sp = CASES["three"]
    zs = skeleton(m, GRID, mass=mass)
    a = pattern_for("paper").route(zs, lane_spacing_m=sp)
    b = zigzag(zs, lane_spacing_m=sp)
    assert np.array_equal(a.xy, b.xy) and np.array_equal(a.kind, b.kind)
    assert np.array_equal(a.zone, b.zone)
    assert isinstance(PATTERNS["paper"], ZigzagPattern)
    with pytest.raises(KeyError, match="known: paper"):
        pattern_for("spiral")


def test_a_spacing_wider_than_the_camera_sees_is_warned_with_the_spacing_that_covers(tmp_path):
    from fm2plan.coverage.sensors import spacing_warning

    cam = {"kind": "camera", "hfov_deg": 60.0, "image_px": 4000}
    m = parse_mission(
        {**BASE, "sensor": cam, "coverage": {"lane_spacing_m": 150.0}, "flight": {"height_agl_m": 60.0}},
        tmp_path,
    )
    full = 2 * 60.0 * math.tan(math.radians(30.0))  # 69.3 m: the footprint at 60 m
    w = spacing_warning(m)
    assert w is not None and "coverage.lane_spacing_m 150 m" in w and f"{full:.1f} m" in w
    m2 = parse_mission({**BASE, "sensor": cam, "flight": {"height_agl_m": 60.0}}, tmp_path)
    assert spacing_warning(m2) is None and lane_spacing_of(m2) == pytest.approx(full)


@pytest.mark.parametrize(
    "bad, where",
    [
        ({"kind": "radar"}, "sensor.kind"),
        ({"kind": "camera", "hfov_deg": 60}, "sensor.image_px"),
        ({"kind": "sweep_width", "sweep_width_m": 50, "law": "cubic"}, "sensor.law"),
        ({"kind": "sweep_width"}, "sensor.sweep_width_m"),
    ],
)
def test_bad_sensor_sections_name_the_field(tmp_path, bad, where):
    with pytest.raises(Exception, match=where.replace(".", r"\.")):
        parse_mission({**BASE, "sensor": bad}, tmp_path)
