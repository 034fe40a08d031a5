"""What a plan finds: POS(t) on the whole probability input, beside the limits of the same effort.

:func:`search_outcome` reads the detection passes of the tracks (:mod:`fm2plan.coverage.pod`) on
the probability grid and gives the curve a SAR coordinator plans by: the probability of success
by each time, on the WHOLE input (mass outside the zones counts where the tracks sweep it; mass
outside the planning grid counts as not found), with the definite-range and Stone limits of the
same effort (:mod:`fm2plan.coverage.limits`), the efficiency ``η(t) = POS(t) / limit(t)``, the
times to POS 0.5 and 0.9 and the expected time to detection. :func:`posterior` is the map after
the search (Bayes), where the next search starts from.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fm2plan.core.model import GROUND, Track
from fm2plan.coverage.limits import limits
from fm2plan.coverage.pod import Passes

__all__ = [
    "SHARES",
    "SearchOutcome",
    "SearchResult",
    "airborne_distance",
    "evaluate_search",
    "posterior",
    "search_outcome",
    "terrain_shadow",
]

SHARES = (0.25, 0.5, 0.75, 1.0)  # shares of the plan's duration at which η is reported


@dataclass(frozen=True)
class SearchOutcome:
    """POS over time and its yardsticks (probabilities are of the whole input, 0..1).

    Parameters
    ----------
    t_s : ndarray, shape (k,), float64, seconds
        Times of the curves, from the first row to the last.
    pos : ndarray, shape (k,)
        Probability of success by each time.
    limit_definite, limit_stone : ndarray, shape (k,)
        Best POS any plan with the same effort could reach by then, definite-range and
        exponential (Stone) laws.
    effort_m2 : ndarray, shape (k,)
        Sweep width × airborne ground track of all UAVs by each time.
    poa_outside_grid : float
        Probability beyond the planning grid (never found here).
    poa_outside_zones : float
        Probability on the grid outside the search zones.
    """

    t_s: np.ndarray
    pos: np.ndarray
    limit_definite: np.ndarray
    limit_stone: np.ndarray
    effort_m2: np.ndarray
    poa_outside_grid: float
    poa_outside_zones: float

    @property
    def final_pos(self) -> float:
        return float(self.pos[-1]) if len(self.pos) else 0.0

    def time_to(self, level: float) -> float | None:
        """First time POS reaches ``level``, seconds (linear between samples), or None."""
        return _time_to(self.t_s, self.pos, level)

    def limit_time_to(self, level: float) -> float | None:
        """First time the definite-range limit reaches ``level``, or None."""
        return _time_to(self.t_s, self.limit_definite, level)

    @property
    def expected_time_s(self) -> float:
        """``∫ (1 - POS(t)) dt`` over the plan: the expected time to detection within it (a
        target not found by the end counts the whole duration)."""
        if len(self.t_s) < 2:
            return 0.0
        return float(np.trapezoid(1.0 - self.pos, self.t_s))

    @property
    def conditional_mean_s(self) -> float | None:
        """Mean detection time of the share found: ``∫ t dPOS / POS_end``."""
        if self.final_pos <= 0:
            return None
        dpos = np.diff(self.pos)
        tm = 0.5 * (self.t_s[1:] + self.t_s[:-1])
        return float((tm * dpos).sum() / self.final_pos)

    def eta(self, share: float) -> float | None:
        """``POS / definite-range limit`` at ``share`` of the duration (None before any effort)."""
        t = self.t_s[0] + share * (self.t_s[-1] - self.t_s[0])
        pos = float(np.interp(t, self.t_s, self.pos))
        lim = float(np.interp(t, self.t_s, self.limit_definite))
        return pos / lim if lim > 0 else None

    def summary(self) -> dict:
        """The figures of ``report.json``'s ``search`` section (plain floats)."""

        def r(v):
            return None if v is None else round(float(v), 6)

        return {
            "final_pos": r(self.final_pos),
            "poa_outside_grid": r(self.poa_outside_grid),
            "poa_outside_zones": r(self.poa_outside_zones),
            "t50_s": r(self.time_to(0.5)),
            "t90_s": r(self.time_to(0.9)),
            "limit_t50_s": r(self.limit_time_to(0.5)),
            "expected_time_s": r(self.expected_time_s),
            "conditional_mean_s": r(self.conditional_mean_s),
            "eta": {f"{int(100 * s)}%": r(self.eta(s)) for s in SHARES},
        }


def _time_to(t, y, level) -> float | None:
    k = np.flatnonzero(np.asarray(y) >= level)
    if not len(k):
        return None
    i = int(k[0])
    if i == 0:
        return float(t[0])
    y0, y1 = y[i - 1], y[i]
    return float(t[i - 1] + (t[i] - t[i - 1]) * (level - y0) / (y1 - y0))


def airborne_distance(tracks: Sequence[Track], times) -> np.ndarray:
    """Ground track flown airborne by all ``tracks`` by each of ``times``, metres."""
    times = np.asarray(times, np.float64)
    total = np.zeros(len(times))
    for tr in tracks:
        t = np.asarray(tr.t, np.float64)
        if len(t) < 2:
            continue
        xy = np.asarray(tr.xyz, np.float64)[:, :2]
        seg = np.hypot(*np.diff(xy, axis=0).T)
        if tr.phase is not None:
            on = np.asarray(tr.phase) != GROUND
            seg = seg * (on[:-1] & on[1:])
        cum = np.r_[0.0, np.cumsum(seg)]
        total += np.interp(times, t, cum)
    return total


def search_outcome(
    passes: Passes,
    prob: np.ndarray,
    cell_area_m2: float,
    tracks: Sequence[Track],
    sweep_width_m: float,
    *,
    poa_outside_grid: float = 0.0,
    zone_labels: np.ndarray | None = None,
    n_times: int = 500,
    extra_times=None,
) -> SearchOutcome:
    """POS(t) of ``passes`` on ``prob`` and the limits of the same effort.

    Parameters
    ----------
    passes : Passes
        The tracks' detection passes on the probability grid.
    prob : ndarray, shape (nx, ny), float64
        Probability mass of each cell: the input's, so that ``prob.sum() + poa_outside_grid``
        is 1.
    cell_area_m2 : float
        Area of a cell.
    tracks : sequence of Track
        The same tracks (their airborne ground track gives the effort).
    sweep_width_m : float
        The sensor's sweep width (the effort per metre of track).
    poa_outside_grid : float
        Probability beyond the grid.
    zone_labels : ndarray, shape (nx, ny), int, optional
        Zone label per cell (0 outside): gives ``poa_outside_zones``.
    n_times : int
        Samples of the curves, evenly spread from the first to the last row.
    extra_times : array_like, optional
        Times sampled too (the sortie boundaries), seconds.
    """
    t0 = min((float(tr.t[0]) for tr in tracks if len(tr.t)), default=0.0)
    t1 = max((float(tr.t[-1]) for tr in tracks if len(tr.t)), default=0.0)
    t = np.linspace(t0, t1, max(int(n_times), 2))
    if extra_times is not None and len(extra_times):
        t = np.union1d(t, np.clip(np.asarray(extra_times, np.float64), t0, t1))
    pos = passes.pos_at(prob, t)
    effort = sweep_width_m * airborne_distance(tracks, t)
    outside_zones = 0.0 if zone_labels is None else float(prob[np.asarray(zone_labels) == 0].sum())
    lim_definite, lim_stone = limits(prob, cell_area_m2, effort)
    return SearchOutcome(
        t_s=t,
        pos=pos,
        limit_definite=lim_definite,
        limit_stone=lim_stone,
        effort_m2=effort,
        poa_outside_grid=float(poa_outside_grid),
        poa_outside_zones=outside_zones,
    )


def posterior(
    prob: np.ndarray, pod: np.ndarray, *, poa_outside_grid: float = 0.0
) -> tuple[np.ndarray, float]:
    """The probability map after a search that did not find the target (Bayes).

    ``p (1 - POD)`` renormalised over everything not found: the grid's remaining mass and the
    mass outside the grid (which no search here reduced).

    Returns
    -------
    posterior : ndarray, shape (nx, ny), float64
        Sums to ``1 - poa_outside_grid'`` with the outside mass renormalised the same way.
    found : float
        The mass found, ``Σ p POD`` (the POS of the search).
    """
    prob = np.asarray(prob, np.float64)
    left = prob * (1.0 - np.asarray(pod, np.float64))
    found = float((prob * np.asarray(pod, np.float64)).sum())
    rest = float(left.sum()) + float(poa_outside_grid)
    if rest <= 0:
        return np.zeros_like(prob), found
    return left / rest, found


def evaluate_search(
    tracks: Sequence[Track],
    sensor,
    terrain,
    prob: np.ndarray,
    *,
    poa_outside_grid: float = 0.0,
    zone_labels: np.ndarray | None = None,
    height_agl_m: float,
    n_times: int = 500,
    extra_times=None,
) -> tuple[SearchOutcome, Passes]:
    """The detection passes of ``tracks`` and the POS(t) they give on ``prob``.

    Parameters
    ----------
    tracks : sequence of Track
    sensor : Sensor
    terrain : Terrain
        Its surface at the cell centres is the target's height and blocks the view.
    prob : ndarray, shape (nx, ny), float64
        The probability input's mass per planning cell (sums to ``1 - poa_outside_grid``).
    poa_outside_grid : float
    zone_labels : ndarray, shape (nx, ny), int, optional
    height_agl_m : float
        The planned height over the ground: the sensor's sweep width there charges the effort.
    n_times : int
        Samples of the curves.
    extra_times : array_like, optional
        Times sampled too (the sortie boundaries).
    """
    from fm2plan.coverage.pod import pass_events

    passes = pass_events(tracks, sensor, terrain.grid, terrain.height)
    out = search_outcome(
        passes,
        prob,
        terrain.grid.cell_area,
        tracks,
        sensor.sweep_width_at(height_agl_m),
        poa_outside_grid=poa_outside_grid,
        zone_labels=zone_labels,
        n_times=n_times,
        extra_times=extra_times,
    )
    return out, passes


@dataclass(frozen=True)
class SearchResult:
    """A plan's search, everything the outputs report of it.

    Parameters
    ----------
    outcome : SearchOutcome
    pod : ndarray, shape (nx, ny), float32
        POD per planning cell.
    posterior : ndarray, shape (nx, ny), float32
        The probability after the search (:func:`posterior`).
    found : float
        The mass found, ``Σ p POD``.
    sensor : Sensor
    lane_spacing_m : float
    sweep_width_m : float
        The sensor's sweep width at the planned height (the effort per metre of track).
    passes_per_zone_cell : float
        Mean number of passes over the cells of the zones.
    hidden_by_terrain : float
        The probability the swaths cross that the terrain hides from the sensor
        (:func:`terrain_shadow`).
    """

    outcome: SearchOutcome
    pod: np.ndarray
    posterior: np.ndarray
    found: float
    sensor: object
    lane_spacing_m: float
    sweep_width_m: float
    passes_per_zone_cell: float
    hidden_by_terrain: float = 0.0


def terrain_shadow(tracks: Sequence[Track], sensor, terrain, prob: np.ndarray, pod: np.ndarray) -> float:
    """The probability the swaths cross that the terrain hides from the sensor: ``Σ p (POD' -
    POD)``, with ``POD'`` the detection of the same passes without the line of sight
    (:func:`fm2plan.coverage.pod.pass_events` ``line_of_sight=False``) and ``pod`` (nx, ny) the
    one with it. The walls of valleys and the far sides of ridges hide ground that the swath's
    width crosses: a camera does not see it, and the POS does not count it. 0 over flat ground.
    """
    from fm2plan.coverage.pod import pass_events

    if float(np.ptp(terrain.height)) == 0.0:  # a plane hides nothing from above it
        return 0.0
    open_pod = pass_events(tracks, sensor, terrain.grid, terrain.height, line_of_sight=False).pod()
    return max(0.0, float(np.sum(np.asarray(prob, float) * (open_pod - np.asarray(pod, float)))))
