"""Timing that respects the vehicle envelope: one time-optimal parameterization for all UAVs.

The formation stage plans every UAV's *geometry* on one common parameter (the leader's arc length,
cut into samples). :func:`time_optimal` then chooses the time of each sample, the same for every
UAV, as fast as the envelope allows every UAV at once: the speed, climb, descent and acceleration
limits hold between any two consecutive samples of every UAV, exactly as they are measured on the
output rows. Because all UAVs share the time of each sample, every relative position (hence the
separation, which the formation stage proved on the samples and between them) is exactly as planned.

This is the discrete form of time-optimal path parameterization (TOPP; Pham & Pham, "A New Approach
to Time-Optimal Path Parameterization Based on Reachability Analysis", IEEE T-RO 2018, the method of
the ``toppra`` package): a backward pass of the largest admissible rates, then a forward pass, each
step a one-dimensional bisection (:mod:`fm2plan._kernels.timing`). The tests compare it with the
analytic trapezoidal profile and with ``toppra`` on the same path.

This module imports numpy; the kernel compiles (or loads from its cache) on first call.
"""

from __future__ import annotations

import math

import numpy as np

from fm2plan.core.envelope import Envelope
from fm2plan.errors import InfeasibleError

__all__ = ["time_optimal", "PLAN_MARGIN"]

#: The timing plans within this fraction of every limit (the minimum speed divided by it), so the
#: rounding of the written rows (1 ms, 1 mm) never puts a row over a hard limit.
PLAN_MARGIN = 0.98


def time_optimal(
    positions,
    envelope: Envelope,
    *,
    leader_cap=None,
    rest_start: bool | None = None,
    rest_end: bool | None = None,
    margin: float = PLAN_MARGIN,
    on_ground=None,
) -> np.ndarray:
    """Sample times of a formation's common parameter within the vehicle envelope.

    Parameters
    ----------
    positions : array_like, shape (U, K, 3), float64, metres
        Every UAV's position at each of the K common samples (UAV 0 is the leader).
    envelope : Envelope
        Limits: ``max_speed_mps``, ``max_climb_mps``, ``max_descent_mps``, ``max_accel_mps2``; a
        fixed-wing also ``min_speed_mps`` (horizontal) and its bank limit (the acceleration limit
        used is ``min(max_accel_mps2, g tan(max_bank_deg))``, which bounds the turn radius).
    leader_cap : array_like, shape (K - 1,), m/s, optional
        An extra speed cap of the leader per segment (its cruise speed scaled by the clearance).
    rest_start, rest_end : bool, optional
        Start from / end at rest (a multirotor; default: not a fixed-wing).
    margin : float
        Plan within this fraction of every limit (:data:`PLAN_MARGIN`).
    on_ground : array_like, shape (U, K - 1), bool, optional
        Segments a UAV rolls on the ground or stands (take-off and landing): no minimum speed
        there (a fixed-wing accelerates from rest and stops).

    Returns
    -------
    ndarray, shape (K,), float64, seconds from 0, strictly increasing.

    Raises
    ------
    InfeasibleError
        A fixed-wing cannot fly the geometry: a UAV holds still, or the UAVs' steps differ more than
        the speed band allows, or a turn is too tight at the minimum speed. The message names the
        sample and the UAV.
    """
    from fm2plan._kernels import timing as K

    p = np.ascontiguousarray(positions, dtype=np.float64)
    if p.ndim != 3 or p.shape[2] != 3 or p.shape[1] < 2:
        raise ValueError(f"positions must be (U, K >= 2, 3), got {p.shape}")
    env = envelope.scaled(margin)
    d = np.ascontiguousarray(np.diff(p, axis=1))
    J = d.shape[1]
    cap = np.full(J, np.inf) if leader_cap is None else np.ascontiguousarray(leader_cap, float)
    if cap.shape != (J,):
        raise ValueError(f"leader_cap must have shape ({J},), got {cap.shape}")
    moving = np.linalg.norm(d, axis=2).max(axis=0) > 0
    if not moving.all():
        raise ValueError("every segment must move at least one UAV (drop repeated samples)")
    amax = env.max_accel_mps2
    if env.fixed_wing:
        amax = min(amax, env.max_lateral_accel_mps2)
    vmin = np.full((p.shape[0], J), env.min_speed_mps if env.fixed_wing else 0.0)
    if on_ground is not None:
        g = np.asarray(on_ground, dtype=bool)
        if g.shape != vmin.shape:
            raise ValueError(f"on_ground must have shape {vmin.shape}, got {g.shape}")
        vmin[g] = 0.0
    if rest_start is None:
        rest_start = not env.fixed_wing
    if rest_end is None:
        rest_end = not env.fixed_wing
    lo = np.empty(J)
    hi = np.empty(J)
    K.segment_bounds(d, cap, env.max_speed_mps, env.max_climb_mps, env.max_descent_mps, vmin, lo, hi)
    x = np.empty(J)
    status, seg = K.time_scale(d, lo, hi, float(amax), bool(rest_start), bool(rest_end), x)
    if status != K.OK:
        raise InfeasibleError(_why(p, d, seg, status, env, envelope), "flight")
    dt = 1.0 / x
    return np.concatenate([[0.0], np.cumsum(dt)])


def _why(p: np.ndarray, d: np.ndarray, seg: int, status: int, env: Envelope, given: Envelope) -> str:
    """A one-line reason for a fixed-wing timing failure at segment ``seg`` of the positions
    ``p`` (U, K, 3), naming the UAV and where it is (metres in the planning CRS); ``env`` the
    envelope planned within (the margin taken), ``given`` the mission's, whose keys it names."""
    step = np.linalg.norm(d[:, seg], axis=1)
    horiz = np.hypot(d[:, seg, 0], d[:, seg, 1])
    u_slow = int(np.argmin(horiz))
    u_fast = int(np.argmax(step))
    who = lambda u: "the leader" if u == 0 else f"follower-{u}"  # noqa: E731
    at = lambda u: f"({p[u, seg, 0]:.0f}, {p[u, seg, 1]:.0f}) m"  # noqa: E731
    if horiz[u_slow] <= 1e-9:
        return (
            f"a fixed-wing cannot hold still: {who(u_slow)} stops at {at(u_slow)} (sample {seg}; "
            f"min_speed_mps {given.min_speed_mps:.3g})"
        )
    ratio = float(step[u_fast] / horiz[u_slow])
    band = env.max_speed_mps / env.min_speed_mps if env.min_speed_mps > 0 else math.inf
    if ratio > band:
        return (
            f"fixed-wing formation: near {at(0)} (sample {seg}) {who(u_fast)} must fly {ratio:.2f}x "
            f"as far as {who(u_slow)}, more than max/min speed ({band:.2f}x) allows; widen the lanes "
            "or the turns, or use a line formation"
        )
    # the tightest turn of the UAVs there: the largest change of heading per metre
    a, b = d[:, max(seg - 1, 0)], d[:, min(seg + 1, d.shape[1] - 1)]
    ha, hb = np.arctan2(a[:, 1], a[:, 0]), np.arctan2(b[:, 1], b[:, 0])
    turn = np.abs((hb - ha + math.pi) % (2.0 * math.pi) - math.pi) / np.maximum(horiz, 1e-9)
    u_turn = int(np.argmax(turn))
    radius = env.min_turn_radius_m(env.min_speed_mps)
    return (
        f"a fixed-wing cannot make the turn of {who(u_turn)} at {at(u_turn)} (sample {seg}): it "
        f"is tighter than the {radius:.0f} m radius that max_accel_mps2 {given.max_accel_mps2:.3g} "
        f"and max_bank_deg {given.max_bank_deg:.3g} allow at min_speed_mps "
        f"{given.min_speed_mps:.3g} (with the planning margin)"
    )
