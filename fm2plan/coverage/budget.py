"""Effort under a budget: Stone's allocation of a survey time among the zones (``coverage.budget_s``).

Under the exponential detection law a cell searched with coverage ``c`` (effort over area) is
found with probability ``1 - exp(-c)``. For a total effort ``Z`` the POS is largest when the
marginal detection rate ``p(x) exp(-c(x))`` is the same ``λ`` wherever effort goes: ``c*(x) =
ln(p(x)/λ)`` where ``p(x) > λ``, zero elsewhere, ``λ`` set by ``∫ c* dA = Z`` (Stone, *Theory of
Optimal Search*, ch. 2; /work/shared/SEARCH.md). Made discrete per zone, with ``p_z`` the zone's
mean density (its probability over its area ``A_z``):

* the zone's coverage is ``c_z = ln(p_z/λ)⁺`` and its effort ``Z_z = A_z c_z``;
* the formation's lanes, each sweeping ``W`` (the spacing at which they just tile the ground),
  are ``S_z = W / c_z`` apart: denser than ``W`` where ``c_z > 1``, sparser where it is below;
* flown at ``v`` its survey time is ``T_z = Z_z / (W v)``, and ``Σ T_z`` is the budget ``B``
  (``λ`` by bisection on ``ln λ``, :func:`stone_lambda`);
* the POD expected is ``1 - exp(-c_z)`` and the POS gained ``poa_z (1 - exp(-c_z))``.

A zone whose mean density is at or under ``λ`` gets no effort (it is not flown). The spacing is
kept at or above ``min_spacing_m`` (lanes closer than the grid's cells sample nothing new).

The rule follows the mission's detection law (:func:`detection_law`): under the inverse-cube law
``c_z = √((4/π) ln(p_z/λ))⁺``; under definite range (the ``swath`` sensor, a footprint, a
camera: POD ``min(c, 1)``) the densest zones are covered whole, lanes ``W`` apart, down to the
zone the budget runs out in (:func:`stone_allocation`). The budget is the survey time per
team: the lanes' flight at cruise speed (transits, climbs and sorties' swaps not counted).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fm2plan.core.model import Zones
from fm2plan.errors import InputError

__all__ = [
    "Allocation",
    "ZoneEffort",
    "detection_law",
    "fit_budget",
    "lanes_length_m",
    "mission_allocation",
    "stone_allocation",
    "stone_lambda",
    "survey_length_m",
]

_BISECT_STEPS = 200
FIT_ROUNDS = 6  # rounds of fitting the lanes' length to the budget (fit_budget)
FIT_TOL = 0.01  # relative: the fit stops when the lanes' time is this close to the budget
#: a zone allocated less coverage is not flown (lanes over 4 W apart: the zone's lane or two
#: cost more than the coverage they stand for; on a two-zone test one 5 km-spaced lane took 7 %
#: of the budget for 0.2 % of the POS)
MIN_COVERAGE = 0.25


@dataclass(frozen=True)
class ZoneEffort:
    """One zone's share of the budget (:func:`stone_allocation`)."""

    label: int
    area_m2: float
    poa: float
    coverage: float  # c_z = ln(p_z / λ)⁺
    spacing_m: float | None  # W / c_z; None: not flown
    time_s: float  # A_z c_z / (W v)
    pod: float  # 1 - exp(-c_z)

    @property
    def pos(self) -> float:
        """The probability the zone's effort is expected to find (exponential law)."""
        return self.poa * self.pod


@dataclass(frozen=True)
class Allocation:
    """Stone's allocation of ``budget_s`` among the zones."""

    budget_s: float
    lam: float  # λ, per m² (the probability's scale)
    width_m: float
    speed_mps: float
    zones: tuple[ZoneEffort, ...]
    effort_budget_s: float | None = None  # the budget Stone's rule was given (fit_budget), else budget_s
    lanes_s: float | None = None  # the zones' transects' length at these spacings over the speed

    def spacing(self) -> dict[int, float]:
        """Label -> lane spacing of every zone that is flown."""
        return {z.label: z.spacing_m for z in self.zones if z.spacing_m is not None}

    @property
    def time_s(self) -> float:
        return float(sum(z.time_s for z in self.zones))

    def report(self, rows: list[dict], survey_s: float | None = None) -> dict:
        """``report.json`` ``allocation``'s figures of the budget: each zone's row of ``rows``
        (``label`` keyed) gets its ``spacing_m`` (None: not flown), ``planned_coverage``,
        ``expected_pod`` and ``expected_pos`` (the row's ``poa`` times that POD); returns the
        ``budget`` section (``lanes_s`` under ``budget_s`` when the budget is more than every
        zone's lanes need: definite range never covers a zone twice)."""
        by = {z.label: z for z in self.zones}
        expected = 0.0
        for row in rows:
            ze = by.get(row["label"])
            if ze is not None:
                pos = float(row["poa"]) * ze.pod  # the row's POA: of the whole probability
                expected += pos
                row.update(
                    spacing_m=ze.spacing_m,
                    planned_coverage=ze.coverage,
                    expected_pod=ze.pod,
                    expected_pos=pos,
                )
        return {
            "budget_s": float(self.budget_s),
            "lambda_per_m2": float(self.lam),
            "effort_budget_s": float(self.effort_budget_s or self.budget_s),
            "lanes_s": None if self.lanes_s is None else float(self.lanes_s),
            "survey_s": None if survey_s is None else float(survey_s),
            "expected_pos": expected,
        }


def _coverage(logratio, law: str):
    """The optimal coverage at ``ln(p/λ)`` (clipped at 0) under ``law`` (module docstring)."""
    r = np.maximum(logratio, 0.0)
    if law == "exponential":
        return r
    if law == "inverse-cube":
        return np.sqrt(4.0 / math.pi * r)
    raise ValueError(f"no closed-form coverage for law {law!r}")


def _pod(c: float, law: str) -> float:
    if law == "exponential":
        return 1.0 - math.exp(-c)
    if law == "inverse-cube":
        return math.erf(0.5 * math.sqrt(math.pi) * c)
    return min(c, 1.0)


def stone_lambda(area_m2, poa, effort_m2: float, law: str = "exponential") -> float:
    """The ``λ`` at which ``Σ A_z c(p_z/λ) = effort_m2``, ``p_z = poa_z / A_z``, with
    ``c = ln(p/λ)⁺`` (exponential law) or ``√((4/π) ln(p/λ)⁺)`` (inverse cube).

    Parameters
    ----------
    area_m2, poa : array_like, shape (n,)
        The zones' areas (> 0) and probabilities (>= 0).
    effort_m2 : float, > 0
        The total effort ``Z = W v B``.

    Returns
    -------
    float
        ``λ`` (bisection on ``ln λ`` to machine precision: the effort is monotone in it).
    """
    a = np.asarray(area_m2, float)
    p = np.asarray(poa, float)
    ok = (a > 0) & (p > 0)
    if not ok.any() or not effort_m2 > 0:
        raise InputError("no zone holds probability to allocate effort to", "coverage.budget_s")
    a, d = a[ok], p[ok] / a[ok]
    ld = np.log(d)

    def effort(loglam: float) -> float:
        return float(np.sum(a * _coverage(ld - loglam, law)))

    hi = float(ld.max())  # effort 0
    lo = hi - 1.0
    while effort(lo) < effort_m2:
        lo -= 2.0 * (hi - lo)
    for _ in range(_BISECT_STEPS):
        mid = 0.5 * (lo + hi)
        if effort(mid) > effort_m2:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-13 * max(1.0, abs(hi)):
            break
    return math.exp(0.5 * (lo + hi))


def stone_allocation(
    zones: Zones,
    prob,
    *,
    width_m: float,
    speed_mps: float,
    budget_s: float,
    min_spacing_m: float = 0.0,
    min_coverage: float = 0.0,
    law: str = "exponential",
) -> Allocation:
    """Stone's allocation of ``budget_s`` of survey among ``zones`` (module docstring).

    Parameters
    ----------
    zones : Zones
    prob : ndarray, shape (nx, ny), float
        Probability (any scale) per planning cell; normalised over the zones' cells.
    width_m : float, metres, > 0
        ``W``: the ground one lane of the formation sweeps (its lanes' spacing without a budget).
    speed_mps : float, > 0
        The survey speed ``v``.
    budget_s : float, seconds, > 0
        The survey time to allocate (the lanes' flight, not the transits).
    min_spacing_m : float, metres
        No zone's lanes closer than this (the coverage is capped at ``W / min_spacing_m``).
    min_coverage : float, >= 0
        A zone whose coverage comes out under this is not flown (whole lanes: a lane or two
        over a zone cost more than the coverage they stand for).
    law : {'exponential', 'inverse-cube', 'definite'}
        The detection law: under ``definite`` range the POD is ``min(c, 1)``, and the optimum
        covers the densest zones whole (``c = 1``, the lanes ``W`` apart) down to the zone the
        budget runs out in, which gets the rest (``c < 1``, its lanes wider apart); ``λ`` is
        that zone's density.

    Returns
    -------
    Allocation
    """
    W, v, B = float(width_m), float(speed_mps), float(budget_s)
    if not (np.isfinite(B) and B > 0):
        raise InputError(f"must be a number > 0, got {budget_s!r}", "coverage.budget_s")
    if not (W > 0 and v > 0):
        raise InputError("the lanes' width and the survey speed must be > 0", "coverage.budget_s")
    prob = np.asarray(prob, float)
    labels = np.asarray(zones.labels)
    inside = labels > 0
    total = float(prob[inside].sum())
    if not total > 0:
        raise InputError("the zones hold no probability to allocate effort to", "coverage.budget_s")
    mass = np.bincount(labels[inside].ravel(), weights=prob[inside].ravel(), minlength=labels.max() + 1)
    area = np.array([float(z.area_m2) for z in zones.zones])
    poa = np.array([float(mass[z.label]) / total for z in zones.zones])
    cmax = W / float(min_spacing_m) if min_spacing_m > 0 else math.inf
    if law == "definite":
        cov, lam = _definite(area, poa, W * v * B)
    else:
        lam = stone_lambda(area, poa, W * v * B, law)
        with np.errstate(divide="ignore"):
            cov = _coverage(
                np.log(np.where((area > 0) & (poa > 0), poa / np.maximum(area, 1e-300), 0.0)) - math.log(lam),
                law,
            )
    out = []
    for z, a, p, c in zip(zones.zones, area, poa, cov):
        c = min(max(float(c), 0.0), cmax)
        if c < min_coverage:
            c = 0.0
        out.append(
            ZoneEffort(
                label=int(z.label),
                area_m2=float(a),
                poa=float(p),
                coverage=c,
                spacing_m=W / c if c > 0 else None,
                time_s=a * c / (W * v),
                pod=_pod(c, law),
            )
        )
    return Allocation(budget_s=B, lam=lam, width_m=W, speed_mps=v, zones=tuple(out))


def _definite(area: np.ndarray, poa: np.ndarray, effort: float) -> tuple[np.ndarray, float]:
    """Definite range: the densest zones covered whole in turn, the last one partly; the
    coverage per zone and ``λ`` (the density of the zone the budget ends in)."""
    d = np.where(area > 0, poa / np.maximum(area, 1e-300), 0.0)
    cov = np.zeros(len(d))
    left = float(effort)
    lam = float(d.max()) if len(d) else 0.0
    for k in np.argsort(-d, kind="stable"):
        if left <= 0 or d[k] <= 0:
            break
        cov[k] = min(1.0, left / area[k])
        left -= cov[k] * area[k]
        lam = float(d[k])
    return cov, lam


def lanes_length_m(trs) -> float:
    """Total length of transects (``zone_transects``' second return), metres."""
    return float(sum(np.linalg.norm(t[:, 1] - t[:, 0], axis=1).sum() for t in trs if len(t)))


def fit_budget(
    zones: Zones,
    prob,
    *,
    width_m: float,
    speed_mps: float,
    budget_s: float,
    turnaround_m: float = 0.0,
    min_spacing_m: float = 0.0,
    law: str = "exponential",
) -> Allocation:
    """:func:`stone_allocation` whose lanes take ``budget_s`` to fly.

    Stone's rule counts the effort inside the zones (``A_z c_z``); the lanes run on past the
    zones' edges by the turnaround and are whole. The budget given to the rule is scaled by the
    ratio of ``budget_s`` to the time of the pos pattern's lanes at the spacings it gives
    (:func:`survey_length_m` at cruise ``speed_mps``), for up to :data:`FIT_ROUNDS` rounds, until that
    time is within :data:`FIT_TOL` of ``budget_s``; the allocation whose lanes come closest is
    returned, with the budget it was given (``effort_budget_s``) and its lanes' time (``lanes_s``).

    Parameters
    ----------
    As :func:`stone_allocation`; ``turnaround_m`` as for ``zone_transects``.

    Returns
    -------
    Allocation
    """
    from dataclasses import replace

    B = float(budget_s)
    eff = B
    best = None
    for _ in range(FIT_ROUNDS):
        al = stone_allocation(
            zones,
            prob,
            width_m=width_m,
            speed_mps=speed_mps,
            budget_s=eff,
            min_spacing_m=min_spacing_m,
            min_coverage=MIN_COVERAGE,
            law=law,
        )
        if not al.spacing():
            raise InputError(f"{B:g} s is too short to fly any zone's lanes", "coverage.budget_s")
        t = survey_length_m(zones, prob, al.spacing(), width_m=width_m, turnaround_m=turnaround_m)
        t /= float(speed_mps)
        al = replace(al, budget_s=B, effort_budget_s=eff, lanes_s=t)
        if best is None or abs(t - B) < abs(best.lanes_s - B):
            best = al
        if not t > 0 or abs(t - B) <= FIT_TOL * B:
            break
        eff *= B / t
    return best


def mission_allocation(mission, zones: Zones, prob, cell_m: float) -> Allocation:
    """:func:`fit_budget` of ``mission.coverage.budget_s`` over ``zones``: the formation's lanes
    (``route_spacing_of``) at the envelope's cruise speed, the mission's turnaround (its default
    as :func:`fm2plan.plan.team.turnaround_m` computes it), no lanes closer than ``cell_m``.

    Parameters
    ----------
    mission : fm2plan.mission.Mission
        With ``coverage.budget_s`` given.
    zones : Zones
    prob : ndarray, shape (nx, ny)
    cell_m : float, metres
        The planning grid's cell.
    """
    from fm2plan.coverage.patterns.zigzag import default_turnaround_m
    from fm2plan.mission.sensing import route_spacing_of

    width = route_spacing_of(mission)
    ta = mission.coverage.turnaround_m
    if ta is None:
        ta = default_turnaround_m(
            tube_radius_m=mission.smoothing.tube_radius_m,
            lane_spacing_m=width,
            cell_m=cell_m,
            envelope=mission.envelope,
        )
    return fit_budget(
        zones,
        prob,
        width_m=width,
        speed_mps=mission.envelope.cruise_speed_mps,
        budget_s=mission.coverage.budget_s,
        turnaround_m=ta,
        min_spacing_m=cell_m,
        law=detection_law(mission),
    )


def detection_law(mission) -> str:
    """The law the allocation optimises for: a ``sweep_width`` sensor's own, else ``definite``
    (the swath, a footprint and a camera see everything within their width)."""
    s = mission.sensor
    return s.law if s.kind == "sweep_width" else "definite"


def survey_length_m(
    zones: Zones,
    prob,
    spacing: dict[int, float],
    *,
    width_m: float,
    turnaround_m: float = 0.0,
    levels: tuple[float, ...] | None = None,
) -> float:
    """Length of the lanes the pos pattern flies over ``zones`` at the zones' ``spacing``
    (:func:`~fm2plan.coverage.patterns.lanes.zone_lanes`, lengthened by
    :func:`~fm2plan.coverage.patterns.pos.band_lanes` and cut into
    :func:`~fm2plan.coverage.patterns.pos.level_pieces`, their overruns and strip passes
    included), metres; no-fly zones left out (a model of the survey time: the same
    function of its arguments wherever it is called)."""
    from fm2plan.core.geometry import path_length
    from fm2plan.coverage.patterns.lanes import zone_lanes
    from fm2plan.coverage.patterns.pos import LEVELS, band_lanes, level_pieces

    labels, trs = zone_lanes(zones, spacing, turnaround_m=turnaround_m)
    W = float(width_m)
    trs = [
        band_lanes(zones, lab, tr, width_m=min(W, float(spacing[lab])), turnaround_m=turnaround_m)
        for lab, tr in zip(labels, trs)
    ]
    pieces = level_pieces(
        zones,
        labels,
        trs,
        np.asarray(prob, float),
        levels=LEVELS if levels is None else levels,
        overrun_m=turnaround_m,
        pass_width_m=W,
    )
    return float(sum(path_length(u) for pc in pieces for u in pc.units))
