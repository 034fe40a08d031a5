"""Airspace inputs: no-fly polygons and obstacles read from GeoJSON onto the planning frame.

References: the metric square a polygon was made from (its area, its cells by a plain
ray-casting point-in-polygon written here), and one-line errors naming the file and feature.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from rasterio.warp import transform

from fm2plan.core.model import Grid
from fm2plan.core.terrain import Terrain
from fm2plan.errors import InputError
from fm2plan.inputs.airspace import DEFAULT_RADIUS_M, read_no_fly, read_obstacles

CRS = "EPSG:32619"
G = Grid(CRS, 316000.0, 4905000.0, 20.0, 80, 60)
TERRAIN = Terrain.from_array(np.zeros(G.shape), G)


def _lonlat(xy):
    xy = np.asarray(xy, float)
    lon, lat = transform(CRS, "EPSG:4326", xy[:, 0].tolist(), xy[:, 1].tolist())
    return [[a, b] for a, b in zip(lon, lat)]


def _write(tmp_path, features, name="a.geojson"):
    p = tmp_path / name
    p.write_text(json.dumps({"type": "FeatureCollection", "features": features}))
    return p


def _poly(ring_xy, holes=()):
    return {
        "type": "Feature",
        "properties": {},
        "geometry": {"type": "Polygon", "coordinates": [_lonlat(ring_xy)] + [_lonlat(h) for h in holes]},
    }


def _inside(px, py, ring):
    """Even-odd ray casting, independent of shapely."""
    x, y = ring[:, 0], ring[:, 1]
    inside = np.zeros(px.shape, bool)
    for i in range(len(ring) - 1):
        xi, yi, xj, yj = x[i], y[i], x[i + 1], y[i + 1]
        cross = ((yi > py) != (yj > py)) & (px < (xj - xi) * (py - yi) / (yj - yi + 1e-300) + xi)
        inside ^= cross
    return inside


def test_no_fly_polygon_is_metric_and_masks_its_cells(tmp_path):
    x0, y0 = G.x0 + 307.0, G.y0 + 203.0  # edges between cell centres
    sq = np.array([[x0, y0], [x0 + 600, y0], [x0 + 600, y0 + 400], [x0, y0 + 400], [x0, y0]])
    hole = np.array(
        [
            [x0 + 200, y0 + 100],
            [x0 + 300, y0 + 100],
            [x0 + 300, y0 + 200],
            [x0 + 200, y0 + 200],
            [x0 + 200, y0 + 100],
        ]
    )
    tri = np.array([[x0 + 800, y0], [x0 + 1200, y0], [x0 + 1000, y0 + 500], [x0 + 800, y0]])
    p = _write(tmp_path, [_poly(sq, [hole]), _poly(tri)])
    geom = read_no_fly(p, TERRAIN)
    assert geom.area == pytest.approx(600 * 400 - 100 * 100 + 0.5 * 400 * 500, rel=1e-6)
    from fm2plan.inputs.airspace import Airspace

    a = Airspace(no_fly=geom)
    X, Y = G.mesh()
    ref = (_inside(X, Y, sq) & ~_inside(X, Y, hole)) | _inside(X, Y, tri)
    got = a.no_fly_mask(G)
    # cells on an edge count as inside for the planner (never entered); away from edges equal
    on_edge = got & ~ref
    assert not (ref & ~got).any()
    assert on_edge.sum() <= 0.05 * ref.sum()
    assert a.in_no_fly(x0 + 50, y0 + 50) and not a.in_no_fly(x0 + 250, y0 + 150)


def test_obstacles_points_and_lines(tmp_path):
    feats = [
        {
            "type": "Feature",
            "properties": {"height_m": 80, "name": "mast"},
            "geometry": {"type": "Point", "coordinates": _lonlat([[G.x0 + 500, G.y0 + 500]])[0]},
        },
        {
            "type": "Feature",
            "properties": {"height_m": 25, "radius_m": 12},
            "geometry": {"type": "Point", "coordinates": _lonlat([[G.x0 + 900, G.y0 + 300]])[0]},
        },
        {
            "type": "Feature",
            "properties": {"height_m": 35},
            "geometry": {
                "type": "LineString",
                "coordinates": _lonlat([[G.x0, G.y0 + 100], [G.x0 + 1500, G.y0 + 900]]),
            },
        },
    ]
    obs = read_obstacles(_write(tmp_path, feats), TERRAIN)
    assert [o.kind for o in obs] == ["point", "point", "line"]
    assert obs[0].name == "mast" and obs[0].radius_m == DEFAULT_RADIUS_M
    np.testing.assert_allclose(obs[0].xy, [[G.x0 + 500, G.y0 + 500]], atol=1e-3)
    assert obs[1].radius_m == 12.0 and obs[2].height_m == 35.0
    np.testing.assert_allclose(obs[2].xy[-1], [G.x0 + 1500, G.y0 + 900], atol=1e-3)


@pytest.mark.parametrize(
    "text,match",
    [
        ("not json", "not GeoJSON"),
        ('{"type": "Topology"}', "not a GeoJSON FeatureCollection"),
        (
            '{"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {}, '
            '"geometry": {"type": "Point", "coordinates": [-71.3, 44.3]}}]}',
            "height_m must be",
        ),
        (
            '{"type": "FeatureCollection", "features": [{"type": "Feature", "properties": '
            '{"height_m": 50, "radius_m": -4}, "geometry": {"type": "Point", "coordinates": '
            "[-71.3, 44.3]}}]}",
            "radius_m must be",
        ),
        (
            '{"type": "FeatureCollection", "features": [{"type": "Feature", "properties": '
            '{"height_m": 50}, "geometry": {"type": "Polygon", "coordinates": [[[0,0],[1,0],[0,1],'
            "[0,0]]]}}]}",
            "Point or LineString",
        ),
        (
            '{"type": "FeatureCollection", "features": [{"type": "Feature", "properties": '
            '{"height_m": 50}, "geometry": {"type": "Point", "coordinates": [-71.3, 95.0]}}]}',
            "RFC 7946",
        ),
        ('{"type": "FeatureCollection", "features": []}', "no obstacle"),
    ],
)
def test_bad_obstacle_files_name_the_file_and_feature(tmp_path, text, match):
    p = tmp_path / "obstacles.geojson"
    p.write_text(text)
    with pytest.raises(InputError, match=match) as e:
        read_obstacles(p, TERRAIN)
    assert "obstacles.geojson" in str(e.value) and "\n" not in str(e.value)


def test_bad_no_fly_files(tmp_path):
    p = _write(
        tmp_path,
        [
            {
                "type": "Feature",
                "properties": {},
                "geometry": {"type": "LineString", "coordinates": [[0, 0], [1, 1]]},
            }
        ],
    )
    with pytest.raises(InputError, match="Polygon or MultiPolygon"):
        read_no_fly(p, TERRAIN)
    p = _write(
        tmp_path,
        [
            {
                "type": "Feature",
                "properties": {},
                "geometry": {"type": "Polygon", "coordinates": [[[0, 0], [1, 1]]]},
            }
        ],
    )
    with pytest.raises(InputError, match="at least 4"):
        read_no_fly(p, TERRAIN)


def test_obstacle_tops_cover_the_cylinder_and_the_wires(tmp_path):
    from fm2plan.inputs.airspace import Airspace

    g = Grid(CRS, 316000.0, 4905000.0, 20.0, 80, 60)
    X, Y = g.mesh()
    terrain = Terrain.from_array(100.0 + 0.05 * (X - g.x0), g)  # a gentle slope
    feats = [
        {
            "type": "Feature",
            "properties": {"height_m": 80, "radius_m": 25},
            "geometry": {"type": "Point", "coordinates": _lonlat([[g.x0 + 400, g.y0 + 400]])[0]},
        },
        {
            "type": "Feature",
            "properties": {"height_m": 30},
            "geometry": {
                "type": "LineString",
                "coordinates": _lonlat([[g.x0 + 900, g.y0], [g.x0 + 900, g.y0 + 1180]]),
            },
        },
    ]
    a = Airspace(obstacles=read_obstacles(_write(tmp_path, feats), terrain))
    tops = a.obstacle_tops(terrain, clearance_m=40.0)
    half = 0.5 * np.sqrt(2.0) * g.cell
    # the mast: every cell within radius + clearance (+ half a diagonal) of its axis
    d = np.hypot(X - (g.x0 + 400), Y - (g.y0 + 400))
    base = 100.0 + 0.05 * 400
    assert np.allclose(tops[d <= 25 + 40], base + 80 + 40, atol=1e-3)
    assert np.all(np.isneginf(tops[(d > 25 + 40 + half) & (np.abs(X - (g.x0 + 900)) > 40 + half)]))
    # the wires: a strip of clearance either side, at the line's height over its own ground
    strip = np.abs(X - (g.x0 + 900)) <= 40
    assert np.allclose(tops[strip], 100.0 + 0.05 * 900 + 30 + 40, atol=1e-3)
