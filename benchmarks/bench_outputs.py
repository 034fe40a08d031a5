"""Output writers at a million rows (issue 15): CSV, GPX and GeoJSON, one-pass vs per-value.

Run ``.venv/bin/python benchmarks/bench_outputs.py [--rows N] [--repeat R]``. One synthetic track
of ``N`` samples (default 1,000,000) with sorties and phases over a small synthetic terrain in UTM
19N. For each format it times the writer as shipped (numbers written in one pass by
``fm2plan.io.tables.text_rows``) and the writer it replaced (kept below: a %-format of the whole
table, ElementTree per point, ``json.dumps`` of lists of floats), checks that both give the same
text, and prints rows per second, best of ``R`` runs (default 3).

``end to end`` includes the conversion to lon/lat (``Terrain.to_lonlat``, rasterio, the same in
both); ``writing`` gives the writer its lon/lat ready-made, i.e. the formatting alone. Kernels are
compiled or loaded from the numba cache before timing.
"""

from __future__ import annotations

import argparse
import json
import os
import time
import xml.etree.ElementTree as ET
from itertools import chain

import numpy as np

from fm2plan.core.model import PHASES, Grid, Track
from fm2plan.core.terrain import Terrain
from fm2plan.io import flightplans, geojson, tables


def _track(n: int) -> tuple[Terrain, Track]:
    g = Grid(crs="EPSG:32619", x0=316000.0, y0=4905000.0, cell=30.0, nx=60, ny=60)
    X, Y = g.mesh()
    terr = Terrain.from_array(1200.0 + 0.1 * (X - g.x0), g, vertical_datum="EGM96 (bench)")
    rng = np.random.default_rng(0)
    s = np.linspace(0.0, 1.0, n)
    x = g.x0 + 50.0 + 1700.0 * s
    y = g.y0 + 900.0 + 600.0 * np.sin(40.0 * np.pi * s)
    z = 1300.0 + rng.normal(0.0, 20.0, n)
    sortie = (1 + np.floor(s * 12)).astype(np.int32)
    phase = rng.integers(0, len(PHASES), n).astype(np.int8)
    tr = Track(
        uav="leader",
        t=s * 40000.0,
        xyz=np.column_stack([x, y, z]),
        agl=z - 1200.0,
        rel_speed=rng.random(n),
        speed_mps=rng.random(n) * 12.0,
        vz_mps=rng.normal(0.0, 1.5, n),
        phase=phase,
        sortie=sortie,
    )
    return terr, tr


class _Ready:
    """A terrain whose lon/lat are computed already (times the writing alone)."""

    def __init__(self, terrain, xyz):
        self.vertical_datum = terrain.vertical_datum
        self._ll = terrain.to_lonlat(xyz[:, 0], xyz[:, 1])

    def to_lonlat(self, x, y):
        return self._ll


# ---- the writers before issue 15 --------------------------------------------------------------


def csv_before(track: Track, terrain) -> str:
    xyz = track.xyz
    lon, lat = terrain.to_lonlat(xyz[:, 0], xyz[:, 1])
    cols = [
        np.asarray(c, float)
        for c in (
            track.t,
            xyz[:, 0],
            xyz[:, 1],
            lon,
            lat,
            xyz[:, 2],
            track.agl,
            track.rel_speed,
            track.speed_mps,
            track.vz_mps,
        )
    ]
    lists = [c.tolist() for c in cols] + [track.sortie.tolist(), np.array(PHASES)[track.phase].tolist()]
    row = ",".join(tables.CSV_FORMATS + ("%d", "%s")) + "\n"
    return (
        ",".join(tables.TRACK_COLUMNS + tables.SORTIE_COLUMNS)
        + "\n"
        + (row * len(xyz)) % tuple(chain.from_iterable(zip(*lists)))
    )


def gpx_before(tracks, terrain, *, name: str) -> str:
    root = ET.Element(
        "gpx", {"version": "1.1", "creator": "fm2plan", "xmlns": "http://www.topografix.com/GPX/1/1"}
    )
    meta = ET.SubElement(root, "metadata")
    ET.SubElement(meta, "name").text = name
    ET.SubElement(
        meta, "desc"
    ).text = f"ele: altitude in the DEM's vertical datum ({terrain.vertical_datum}), metres"
    for tr in tracks:
        trk = ET.SubElement(root, "trk")
        ET.SubElement(trk, "name").text = tr.uav
        seg = ET.SubElement(trk, "trkseg")
        for lat, lon, alt in flightplans.lat_lon_alt(terrain, tr.xyz):
            pt = ET.SubElement(seg, "trkpt", {"lat": f"{lat:.7f}", "lon": f"{lon:.7f}"})
            ET.SubElement(pt, "ele").text = f"{alt:.2f}"
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def geojson_before(terrain, xyz) -> str:
    lon, lat = terrain.to_lonlat(xyz[:, 0], xyz[:, 1])
    lon, lat = np.round(lon, 7), np.round(lat, 7)
    alt = np.round(xyz[:, 2], 2)
    coords = [[float(a), float(b), float(c)] for a, b, c in zip(lon, lat, alt)]
    fc = {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "geometry": {"type": "LineString", "coordinates": coords},
                "properties": {"kind": "trajectory"},
            }
        ],
    }
    return json.dumps(fc, separators=(",", ":"), ensure_ascii=False, allow_nan=False) + "\n"


def geojson_after(terrain, xyz) -> str:
    f = geojson.trajectory_feature(terrain, "leader", xyz)
    fc = {
        "type": "FeatureCollection",
        "features": [{"type": "Feature", "geometry": f["geometry"], "properties": {"kind": "trajectory"}}],
    }
    return geojson.dumps(fc)


def _best(fn, repeat):
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def measure(
    rows: int = 1_000_000,
    repeat: int = 3,
    repeat_before: int | None = None,
    what: tuple[str, ...] = ("end to end", "writing"),
) -> list[dict]:
    """Time each format's writers (``repeat`` runs of the shipped one, ``repeat_before``, default
    ``repeat``, of the one it replaced, best kept); print the table and return its rows."""
    repeat_before = repeat if repeat_before is None else repeat_before
    terr, tr = _track(rows)
    small = Track(**{k: (v[:50] if isinstance(v, np.ndarray) else v) for k, v in tr.__dict__.items()})
    tables.track_csv(small, terr)  # compile / load the kernel
    ready = _Ready(terr, tr.xyz)
    cases = [
        ("CSV", "end to end", lambda: csv_before(tr, terr), lambda: tables.track_csv(tr, terr)),
        ("CSV", "writing", lambda: csv_before(tr, ready), lambda: tables.track_csv(tr, ready)),
        (
            "GPX",
            "end to end",
            lambda: gpx_before([tr], terr, name="b"),
            lambda: flightplans.gpx([tr], terr, name="b"),
        ),
        (
            "GPX",
            "writing",
            lambda: gpx_before([tr], ready, name="b"),
            lambda: flightplans.gpx([tr], ready, name="b"),
        ),
        ("GeoJSON", "end to end", lambda: geojson_before(terr, tr.xyz), lambda: geojson_after(terr, tr.xyz)),
        ("GeoJSON", "writing", lambda: geojson_before(ready, tr.xyz), lambda: geojson_after(ready, tr.xyz)),
    ]
    print(
        f"{rows:,} rows, best of {repeat} ({repeat_before} before); load average "
        f"{os.getloadavg()[0]:.2f} ({os.cpu_count()} cores)"
    )
    print(f"| {'figure':<20} | {'goal':>12} | {'before':>12} | {'measured':>12} | same text |")
    print(f"|{'-' * 22}|{'-' * 14}|{'-' * 14}|{'-' * 14}|-----------|")
    out = []
    for fmt, kind, before, after in cases:
        if kind not in what:
            continue
        tb, a = _best(before, repeat_before)
        ta, b = _best(after, repeat)
        out.append(dict(format=fmt, what=kind, before=rows / tb / 1e6, after=rows / ta / 1e6, same=a == b))
        print(
            f"| {fmt + ' ' + kind:<20} | {'>= 1.0 M/s':>12} | {rows / tb / 1e6:>8.2f} M/s "
            f"| {rows / ta / 1e6:>8.2f} M/s | {str(a == b):<9} |",
            flush=True,
        )
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    return out


def figures(quick: bool = False) -> list[dict]:
    """The writers end to end as rows of the common table, goal >= 1 M rows/s each (the writers
    replaced timed once; ``quick``: 100,000 rows, 1 run)."""
    from _figures import figure

    rows = 100_000 if quick else 1_000_000
    return [
        figure(
            f"writer {r['format']}, {rows:,}-row track, end to end",
            r["after"],
            "M rows/s",
            goal=(">=", 1.0),
            peer=r["before"],
            peer_name="before issue 15",
            ratio=r["after"] / r["before"],
            note="same text as before" if r["same"] else "TEXT DIFFERS from before",
        )
        for r in measure(rows, 1 if quick else 3, 1, what=("end to end",))
    ]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    measure(args.rows, args.repeat)


if __name__ == "__main__":
    main()
