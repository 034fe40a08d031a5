"""``mission.kml``: the search for Google Earth and CalTopo/SARTopo (KML 2.2, written with
``fastkml``: valid against the OGC KML 2.2 schema).

Folders, in order: ``Zones`` (one polygon per search zone, its POA and area), ``Sectors`` (a
several-team run: each team's sector), ``No-fly zones`` (polygons with their holes),
``Obstacles`` (points and lines with their height), ``Sites`` (the launch and landing sites),
``Tracks`` (a folder per team, if any, then
per UAV, one line per sortie: the airborne samples of the CSV, ground time left out).

Altitudes: the polygons and obstacles are clamped to the ground; the tracks are
``altitudeMode`` **absolute**: metres above mean sea level, the DEM's heights as they are (the
CSV's ``alt_m``), which Google Earth reads as heights above its EGM96 sea level
(:mod:`fm2plan.inputs.geoid`: the DEM's datum is taken as EGM96). The document's description
says so.

A track is drawn through few of its samples, every sample within :data:`TRACK_TOLERANCE_M` of
the line (3D Douglas–Peucker, :func:`fm2plan.io.flightplans.thin_waypoints`), the tolerance
raised up to :data:`TRACK_MAX_TOLERANCE_M` should that keep more than :data:`TRACK_POINTS`
vertices; the tolerance used is in the line's description. Positions are rounded as in the CSV (7
decimals of degrees; altitudes 2 decimals).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from fm2plan.core.model import GROUND, Track

__all__ = [
    "TRACK_MAX_TOLERANCE_M",
    "TRACK_POINTS",
    "TRACK_TOLERANCE_M",
    "mission_kml",
    "mission_sites",
    "track_pieces",
    "write_mission_kml",
]

TRACK_POINTS = 5_000  # vertices of one UAV's sortie, at most
TRACK_TOLERANCE_M = 1.0  # no sample farther from its drawn line ...
TRACK_MAX_TOLERANCE_M = 10.0  # ... unless TRACK_POINTS vertices need more, up to this
# KML colours (aabbggrr)
ZONE_COLOUR = "ff00a5ff"  # orange
SECTOR_COLOURS = ("ffb4771f", "ff0e7fff", "ff2ca02c", "ff2827d6", "ffbd6794", "ff4b568c")
NO_FLY_COLOUR = "ff0000ff"  # red
OBSTACLE_COLOUR = "ff00ffff"  # yellow
SITE_COLOUR = "ff00ff00"  # green
TRACK_COLOURS = ("ff0000ff", "ffff0000", "ff00c000", "ffff00ff", "ff00ffff", "ffffff00")
FILL_ALPHA = "50"


def track_pieces(track: Track) -> list[tuple[int | None, int, int]]:
    """``(sortie, start, stop)`` row ranges of a track's lines: the whole track (sortie None)
    without a launch site, else each sortie's airborne rows (its ground rows left out)."""
    from fm2plan.io.flightplans import sortie_runs

    n = len(track.t)
    if track.sortie is None:
        return [(None, 0, n)] if n else []
    labels = np.where(np.asarray(track.phase) == GROUND, 0, np.asarray(track.sortie))
    return [(k, a, b) for k, a, b in sortie_runs(labels, n, track.uav)]


def _style(sid: str, line: str, width: float, fill: str | None = None):
    from fastkml import styles

    parts = [styles.LineStyle(color=line, width=width)]
    if fill is not None:
        parts.append(styles.PolyStyle(color=fill, fill=True, outline=True))
    return styles.Style(id=sid, styles=parts)


def _h_mm(seconds: float) -> str:
    m = int(round(float(seconds) / 60.0))
    return f"{m // 60}:{m % 60:02d}"


def _polygon(name: str, description: str, style: str, geom: dict):
    """A ground polygon placemark of a GeoJSON Polygon (first ring outer, the others holes)."""
    import pygeoif.geometry as geo
    from fastkml import features, geometry, styles
    from fastkml.enums import AltitudeMode

    rings = [[tuple(p[:2]) for p in ring] for ring in geom["coordinates"]]
    return features.Placemark(
        name=name,
        description=description,
        style_url=styles.StyleUrl(url=f"#{style}"),
        kml_geometry=geometry.Polygon(
            altitude_mode=AltitudeMode.clamp_to_ground, geometry=geo.Polygon(rings[0], rings[1:])
        ),
    )


def mission_kml(
    terrain,
    features: Sequence[dict],
    tracks: Sequence[tuple[str | None, Track]],
    *,
    name: str,
    sites: Sequence[tuple[str, tuple[float, float]]] = (),
) -> str:
    """The KML document of a run (module notes).

    Parameters
    ----------
    terrain : Terrain
        ``to_lonlat`` of the planning CRS and ``vertical_datum``.
    features : sequence of dict
        GeoJSON features of the run (:func:`fm2plan.io.geojson.mission_feature_collection`, and
        the teams' ``kind: sector`` ones): their ``zone``, ``sector``, ``no_fly`` and
        ``obstacle`` kinds are drawn; the trajectories are drawn from ``tracks``.
    tracks : sequence of (team, Track)
        Each UAV's track, with its team's name (None for a one-team run).
    name : str
        The document's name.
    sites : sequence of (str, (lon, lat))
        Named ground points (``launch``, ``landing``), degrees.

    Returns
    -------
    str
        UTF-8 KML 2.2 text with its declaration, valid against the OGC schema.
    """
    import pygeoif.geometry as geo
    from fastkml import containers, geometry, kml, styles
    from fastkml import features as kf
    from fastkml.enums import AltitudeMode

    from fm2plan.io.flightplans import thin_waypoints

    by_kind: dict[str, list[dict]] = {}
    for f in features:
        by_kind.setdefault(f["properties"].get("kind"), []).append(f)
    sheet = [
        _style("zone", ZONE_COLOUR, 2, FILL_ALPHA + ZONE_COLOUR[2:]),
        _style("no-fly", NO_FLY_COLOUR, 3, FILL_ALPHA + NO_FLY_COLOUR[2:]),
        _style("obstacle", OBSTACLE_COLOUR, 3),
    ]
    folders = []
    if by_kind.get("zone"):
        folders.append(
            containers.Folder(
                name="Zones",
                features=[
                    _polygon(
                        f"zone {p['label']}",
                        f"POA {p['poa']:.3f}, {p['area_m2'] / 1e6:.2f} km²",
                        "zone",
                        f["geometry"],
                    )
                    for f in by_kind["zone"]
                    for p in (f["properties"],)
                ],
            )
        )
    if by_kind.get("sector"):
        teams = list(dict.fromkeys(f["properties"]["team"] for f in by_kind["sector"]))
        for k in range(len(teams)):
            c = SECTOR_COLOURS[k % len(SECTOR_COLOURS)]
            sheet.append(_style(f"sector-{k + 1}", c, 3, FILL_ALPHA + c[2:]))
        folders.append(
            containers.Folder(
                name="Sectors",
                features=[
                    _polygon(
                        f"sector {p['team']}",
                        f"team {p['team']}: POA {p['poa']:.3f}, {p['area_m2'] / 1e6:.2f} km², "
                        f"estimated {_h_mm(p['estimated_s'])} h:mm",
                        f"sector-{teams.index(p['team']) + 1}",
                        f["geometry"],
                    )
                    for f in by_kind["sector"]
                    for p in (f["properties"],)
                ],
            )
        )
    if by_kind.get("no_fly"):
        folders.append(
            containers.Folder(
                name="No-fly zones",
                features=[
                    _polygon(
                        f"no-fly {k}", f"{f['properties']['area_m2'] / 1e6:.3f} km²", "no-fly", f["geometry"]
                    )
                    for k, f in enumerate(by_kind["no_fly"], start=1)
                ],
            )
        )
    if by_kind.get("obstacle"):
        marks = []
        for f in by_kind["obstacle"]:
            p, g = f["properties"], f["geometry"]
            if g["type"] == "Point":
                shape = geometry.Point(geometry=geo.Point(*g["coordinates"][:2]))
            else:
                shape = geometry.LineString(
                    altitude_mode=AltitudeMode.clamp_to_ground,
                    geometry=geo.LineString([tuple(q[:2]) for q in g["coordinates"]]),
                )
            marks.append(
                kf.Placemark(
                    name=p.get("name") or "obstacle",
                    description=f"{p['height_m']} m high",
                    style_url=styles.StyleUrl(url="#obstacle"),
                    kml_geometry=shape,
                )
            )
        folders.append(containers.Folder(name="Obstacles", features=marks))
    if sites:
        sheet.append(_style("site", SITE_COLOUR, 3))
        folders.append(
            containers.Folder(
                name="Sites",
                features=[
                    kf.Placemark(
                        name=label,
                        style_url=styles.StyleUrl(url="#site"),
                        kml_geometry=geometry.Point(geometry=geo.Point(float(at[0]), float(at[1]))),
                    )
                    for label, at in sites
                ],
            )
        )
    if tracks:
        uavs = list(dict.fromkeys(tr.uav for _, tr in tracks))
        for k in range(len(uavs)):
            sheet.append(_style(f"track-{k + 1}", TRACK_COLOURS[k % len(TRACK_COLOURS)], 2))
        by_team: dict = {}
        for team, tr in tracks:
            xyz = np.asarray(tr.xyz, dtype=np.float64)
            lon, lat = terrain.to_lonlat(xyz[:, 0], xyz[:, 1])
            pos = np.column_stack(
                [
                    np.round(np.asarray(lon, float), 7),
                    np.round(np.asarray(lat, float), 7),
                    np.round(xyz[:, 2], 2),
                ]
            )
            lines = []
            for sortie, a, b in track_pieces(tr):
                th = thin_waypoints(
                    xyz[a:b],
                    tolerance_m=TRACK_TOLERANCE_M,
                    max_points=TRACK_POINTS,
                    max_tolerance_m=TRACK_MAX_TOLERANCE_M,
                )
                rows = a + np.asarray(th.indices, dtype=np.int64)
                label = tr.uav if sortie is None else f"{tr.uav} sortie {sortie}"
                lines.append(
                    kf.Placemark(
                        name=label,
                        description=(
                            f"{label}{'' if team is None else f' (team {team})'}: "
                            f"{_h_mm(tr.t[b - 1] - tr.t[a])} h:mm airborne, {b - a} samples drawn "
                            f"through {len(rows)}, every one within {th.tolerance_m:.2f} m; altitudes "
                            "absolute (metres above mean sea level, the DEM's datum)"
                        ),
                        style_url=styles.StyleUrl(url=f"#track-{uavs.index(tr.uav) + 1}"),
                        kml_geometry=geometry.LineString(
                            altitude_mode=AltitudeMode.absolute,
                            geometry=geo.LineString(pos[rows].tolist()),
                        ),
                    )
                )
            by_team.setdefault(team, []).append(containers.Folder(name=tr.uav, features=lines))
        inner = (
            by_team[None]
            if list(by_team) == [None]
            else [containers.Folder(name=f"team {t}", features=fs) for t, fs in by_team.items()]
        )
        folders.append(containers.Folder(name="Tracks", features=inner))
    doc = containers.Document(
        name=name,
        description=(
            "fm2plan search plan. Track altitudes are absolute (altitudeMode absolute): metres "
            f"above mean sea level in the DEM's vertical datum ({terrain.vertical_datum}), taken "
            "as EGM96 heights, the CSV's alt_m. Zones, sectors, no-fly zones and obstacles are "
            f"clamped to the ground. Planning CRS: {terrain.grid.crs}."
        ),
        styles=sheet,
        features=folders,
    )
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        + kml.KML(features=[doc]).to_string(prettyprint=True)
        + "\n"
    )


def mission_sites(mission, team: str | None = None) -> list[tuple[str, tuple[float, float]]]:
    """The launch and landing sites of a (one-team) mission, named for :func:`mission_kml`."""
    out = []
    who = "" if team is None else f" {team}"
    if mission.launch is not None:
        out.append((f"launch{who}", tuple(mission.launch.at)))
        land = mission.landing.at if mission.landing is not None else None
        if land is not None and tuple(land) != tuple(mission.launch.at):
            out.append((f"landing{who}", tuple(land)))
    return out


def write_mission_kml(job, fc: dict) -> None:
    """The ``kml`` format's writer (:mod:`fm2plan.io.formats`): ``mission.kml`` of the run's
    zones, no-fly zones, obstacles and tracks into the job's staging folder."""
    m = job.mission
    text = mission_kml(
        job.terrain,
        fc["features"],
        [(None, tr) for tr in job.result.formation.tracks],
        name=m.name,
        sites=mission_sites(m),
    )
    job.put("mission.kml", text)
