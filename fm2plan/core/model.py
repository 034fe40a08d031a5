"""Typed values passed between stages (STYLE rule 4).

Every value here lives in one **metric planning frame**: a projected CRS in metres (the DEM's own if
it is projected, else the local UTM zone). Conversion to and from lon/lat happens only at the edges
(:mod:`fm2plan.core.terrain` provides it, ``io/`` uses it).

Array convention
----------------
Every gridded array is indexed ``[ix, iy]`` (or ``[ix, iy, iz]``): axis 0 runs east (x), axis 1
north (y), axis 2 up (z). Cell ``(ix, iy)`` has its centre at ``(x0 + ix*cell, y0 + iy*cell)``,
so ``(x0, y0)`` is the centre of the south-west cell. With this convention the metric coordinates
used by :mod:`fm2plan.numerics.fm2` (cell index × spacing) are just ``(x - x0, y - y0, z - z0)``.

This module imports numpy only.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

TRANSECT = 0
TRANSIT = 1

#: Phases of a launch-to-landing timeline (:attr:`Track.phase` holds their index).
PHASES = ("takeoff", "transit", "survey", "return", "landing", "ground")
TAKEOFF, TRANSIT_OUT, SURVEY, RETURN, LANDING, GROUND = range(len(PHASES))
#: Phases exempt from ``flight.min_agl_m`` (on or near the ground).
LOW_PHASES = (TAKEOFF, LANDING, GROUND)

#: Why a follower's shape scale is reduced (:attr:`Formation.shape_reason` holds their index; the
#: formation kernel's ``WHY_*`` codes are the first five): ``terrain`` the ground or obstacles
#: near the slot, ``no_fly`` a no-fly zone, ``saturation`` only the gray level's ramp
#: (``smoothing.saturation_m``: the slot is clear in metres), ``grid_edge`` the slot clipped to
#: the planning grid, ``turns`` a fixed-wing's offsets in turns, ``off_slot`` a follower away from
#: its slot (repairs of the separation and the height), ``transit`` a multirotor's shape closed
#: on purpose for a sortie's transit (``coverage.pattern: pos``: nothing to change, and not
#: counted as the shape flown, :func:`fm2plan.io.shape_stats.shape_summary`).
SHAPE_REASONS = ("none", "terrain", "no_fly", "saturation", "grid_edge", "turns", "off_slot", "transit")
#: The mission key that changes each reason (:data:`SHAPE_REASONS`, ``none`` and ``transit``
#: have none).
SHAPE_REASON_KEYS = {
    "terrain": "formation.spacing_m",
    "no_fly": "airspace.no_fly",
    "saturation": "smoothing.saturation_m",
    "grid_edge": "terrain.margin_m",
    "turns": "formation.spacing_m",
    "off_slot": "formation.min_separation_m",
}


@dataclass(frozen=True)
class Grid:
    """A regular metric grid in the planning CRS.

    Parameters
    ----------
    crs : str
        The planning CRS as WKT or an authority string (``EPSG:32619``).
    x0, y0 : float
        Centre of the south-west cell ``[0, 0]``, metres.
    cell : float
        Cell size in x and y, metres.
    nx, ny : int
        Number of cells along x (east) and y (north).
    """

    crs: str
    x0: float
    y0: float
    cell: float
    nx: int
    ny: int

    @property
    def shape(self) -> tuple[int, int]:
        return (self.nx, self.ny)

    @property
    def xs(self) -> np.ndarray:
        """Cell-centre x coordinates, shape (nx,), metres."""
        return self.x0 + self.cell * np.arange(self.nx)

    @property
    def ys(self) -> np.ndarray:
        """Cell-centre y coordinates, shape (ny,), metres."""
        return self.y0 + self.cell * np.arange(self.ny)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """Outer edges ``(xmin, ymin, xmax, ymax)``, metres."""
        h = 0.5 * self.cell
        return (
            self.x0 - h,
            self.y0 - h,
            self.x0 + (self.nx - 1) * self.cell + h,
            self.y0 + (self.ny - 1) * self.cell + h,
        )

    @property
    def cell_area(self) -> float:
        return self.cell * self.cell

    def xy_to_ij(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """Fractional cell indices of metric points (no rounding, no bounds check)."""
        return ((np.asarray(x, float) - self.x0) / self.cell, (np.asarray(y, float) - self.y0) / self.cell)

    def ij_to_xy(self, i, j) -> tuple[np.ndarray, np.ndarray]:
        """Metric coordinates of (fractional) cell indices."""
        return (self.x0 + np.asarray(i, float) * self.cell, self.y0 + np.asarray(j, float) * self.cell)

    def nearest_ij(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """Indices (intp) of the cell whose square holds each metric point: its nearest centre,
        halves up (:func:`fm2plan.core.gridops.nearest`), clipped to the grid."""
        from fm2plan.core.gridops import nearest

        fi, fj = self.xy_to_ij(x, y)
        return (
            np.clip(nearest(fi), 0, self.nx - 1).astype(np.intp),
            np.clip(nearest(fj), 0, self.ny - 1).astype(np.intp),
        )

    def contains(self, x, y) -> np.ndarray:
        """True where metric points lie inside the grid's outer edges."""
        xmin, ymin, xmax, ymax = self.bounds
        x = np.asarray(x, float)
        y = np.asarray(y, float)
        return (x >= xmin) & (x <= xmax) & (y >= ymin) & (y <= ymax)

    def mesh(self) -> tuple[np.ndarray, np.ndarray]:
        """Cell-centre coordinates as two (nx, ny) arrays."""
        return np.meshgrid(self.xs, self.ys, indexing="ij")


@dataclass(frozen=True)
class Mixture:
    """A 2D Gaussian mixture in the metric planning frame (output of ``fit``).

    Parameters
    ----------
    weights : ndarray, shape (k,), float64
        Mixing weights, summing to 1.
    means : ndarray, shape (k, 2), float64
        Component means (x, y), metres.
    covariances : ndarray, shape (k, 2, 2), float64
        Component covariances, m².
    """

    weights: np.ndarray
    means: np.ndarray
    covariances: np.ndarray
    bic: float | None = None

    @property
    def k(self) -> int:
        return int(self.weights.shape[0])

    def density(self, x, y) -> np.ndarray:
        """Mixture probability density at metric points, per m² (same shape as ``x``)."""
        x = np.asarray(x, float)
        y = np.asarray(y, float)
        out = np.zeros(np.broadcast(x, y).shape)
        for w, mu, cov in zip(self.weights, self.means, self.covariances):
            inv = np.linalg.inv(cov)
            det = np.linalg.det(cov)
            dx = x - mu[0]
            dy = y - mu[1]
            q = inv[0, 0] * dx * dx + 2.0 * inv[0, 1] * dx * dy + inv[1, 1] * dy * dy
            out += w * np.exp(-0.5 * q) / (2.0 * np.pi * np.sqrt(det))
        return out


@dataclass(frozen=True)
class Zone:
    """One connected region of the search area (output of ``skeleton``).

    Parameters
    ----------
    label : int
        1-based label in :attr:`Zones.labels`.
    area_m2 : float
        Area of the zone, m².
    poa : float
        Probability of area: the probability mass inside the zone (0..1).
    axis : ndarray, shape (n, 2), float64
        Medial axis (pruned to its main curve) as a metric polyline.
    outline : ndarray, shape (m, 2), float64
        Outer boundary as a closed metric ring (first point == last), counter-clockwise.
    """

    label: int
    area_m2: float
    poa: float
    axis: np.ndarray
    outline: np.ndarray


@dataclass(frozen=True)
class Zones:
    """The search zones on the planning grid.

    Parameters
    ----------
    grid : Grid
        The planning grid.
    labels : ndarray, shape (nx, ny), int32
        0 outside every zone, else the zone's label.
    level : float
        Density threshold that defines the zones, per m².
    zones : list of Zone
    excluded_poa : float
        Probability of the level set that lies in no-fly zones: not searchable (0..1).
    unreachable_poa : float
        Probability of the level set that no legal route reaches under the ceiling (beyond
        cliffs higher than the band): not searchable either (0..1).
    """

    grid: Grid
    labels: np.ndarray
    level: float
    zones: list[Zone] = field(default_factory=list)
    excluded_poa: float = 0.0
    unreachable_poa: float = 0.0


@dataclass(frozen=True)
class Path2D:
    """The lawnmower path on the ground (output of ``zigzag``).

    Parameters
    ----------
    xy : ndarray, shape (n, 2), float64
        Vertices, metres.
    kind : ndarray, shape (n,), int8
        ``TRANSECT`` (0) where the segment that *starts* at this vertex sweeps a zone,
        ``TRANSIT`` (1) where it links transects or zones.
    zone : ndarray, shape (n,), int32
        Label of the zone the vertex belongs to (0 on transits between zones).
    lane_spacing_m : float
        Track spacing used, metres.
    """

    xy: np.ndarray
    kind: np.ndarray
    zone: np.ndarray
    lane_spacing_m: float


@dataclass(frozen=True)
class Path3D:
    """A 3D flight path (output of ``smooth``), metric (x, y, z); z is altitude in the DEM's datum.

    Parameters
    ----------
    xyz : ndarray, shape (n, 3), float64
    agl : ndarray, shape (n,), float64
        Height above ground at each point, metres.
    ideal : ndarray, shape (m, 3), float64
        The lifted zigzag before smoothing (for profiles and comparison).
    nz : int
        Vertical levels of the smoothing grid.
    fast : ndarray, shape (n,), bool, or None
        Per point: on a long link between zones, flown at its transit level and the cruise
        speed, the shape closed (:func:`fm2plan.plan.links.linked_leader`); None: none.
    """

    xyz: np.ndarray
    agl: np.ndarray
    ideal: np.ndarray
    nz: int = 0
    fast: np.ndarray | None = None


@dataclass(frozen=True)
class Track:
    """One UAV's time-synchronised trajectory (output of ``formation``).

    Parameters
    ----------
    uav : str
        ``leader``, ``follower-1``, ...
    t : ndarray, shape (n,), float64
        Time since launch, seconds.
    xyz : ndarray, shape (n, 3), float64
        Metric position, metres (z: altitude in the DEM's datum).
    agl : ndarray, shape (n,), float64
        Height above the surface (max of the DEM and the sea), metres.
    rel_speed : ndarray, shape (n,), float64
        Recommended relative speed (the gray level W at the UAV, paper Fig. 21), 0..1.
    speed_mps : ndarray, shape (n,), float64
        Planned 3D speed of the segment that starts at each sample (the last sample repeats the
        last segment's), m/s.
    vz_mps : ndarray, shape (n,), float64
        Planned vertical rate of the same segment, m/s (positive up).
    phase : ndarray, shape (n,), int8, or None
        Index into :data:`PHASES` per sample, with a launch site; None: all survey (a plan that
        starts and ends in the air).
    sortie : ndarray, shape (n,), int32, or None
        Sortie number (1, 2, ...) per sample, with a launch site.
    vehicle : str or None
        The vehicle of a surface leader's formation (``surface``, ``underwater``); None: the
        mission's aircraft (``flight.vehicle``).
    depth_m : ndarray, shape (n,), float64, or None
        An underwater vehicle's depth below the sea surface, metres (positive down); else None.
    """

    uav: str
    t: np.ndarray
    xyz: np.ndarray
    agl: np.ndarray
    rel_speed: np.ndarray
    speed_mps: np.ndarray
    vz_mps: np.ndarray
    phase: np.ndarray | None = None
    sortie: np.ndarray | None = None
    vehicle: str | None = None
    depth_m: np.ndarray | None = None


@dataclass(frozen=True)
class Sortie:
    """One flight from take-off to landing (output of the sorties planning).

    Parameters
    ----------
    number : int
        1, 2, ...
    t_start_s, t_end_s : float, seconds
        First lift-off and last touchdown of any UAV.
    airborne_s : float, seconds
        The longest lift-off-to-touchdown time of the sortie's UAVs (what the battery sees).
    distance_m : float, metres
        The leader's 3D distance from lift-off to touchdown.
    survey : (int, int)
        The zigzag vertices the sortie's survey flies, first and last (the next sortie resumes
        at the last).
    survey_t_s : (float, float), seconds
        When the leader starts and ends the survey.
    """

    number: int
    t_start_s: float
    t_end_s: float
    airborne_s: float
    distance_m: float
    survey: tuple[int, int]
    survey_t_s: tuple[float, float]


@dataclass(frozen=True)
class Formation:
    """All UAVs' tracks, on a common time base.

    ``slot_error_m`` maps each follower to its distance from its (deformed) slot at every sample,
    metres (the formation-keeping error). ``sorties`` is empty for a plan that starts and ends in
    the air, else one :class:`Sortie` per flight (the tracks then carry ``phase`` and
    ``sortie``). ``offsets_m`` gives each follower's nominal (back, right, up) offset, metres;
    ``shape_scale`` its planned shape scale at every sample (float64, 1 the whole shape, NaN on
    the take-off and landing samples) and ``shape_reason`` why it is reduced (int8 indices into
    :data:`SHAPE_REASONS`).
    """

    tracks: list[Track]
    min_separation_m: float = float("nan")
    slot_error_m: dict[str, np.ndarray] = field(default_factory=dict)
    sorties: list[Sortie] = field(default_factory=list)
    offsets_m: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    shape_scale: dict[str, np.ndarray] = field(default_factory=dict)
    shape_reason: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def sortie_bounds(self) -> list[float] | None:
        """Each sortie's start and end times, flattened (``[t0, t1, t0, t1, ...]``, seconds),
        as :func:`fm2plan.io.outputs.plan_search` takes them; None without sorties."""
        return [t for s in self.sorties for t in (s.t_start_s, s.t_end_s)] or None
