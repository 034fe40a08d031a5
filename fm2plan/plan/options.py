"""The keyword arguments the smooth and formation stages take, from a mission and its clearance.

Written once here so that the one-team stages (:mod:`fm2plan.plan.team`) and the sorties
(:mod:`fm2plan.plan.sorties`) give :func:`fm2plan.flight.smooth.smooth` and
:func:`fm2plan.flight.formation.formation` the same values; what the flights keep clear of is the
one ``clearance`` value (:class:`fm2plan.core.clearance.Clearance`).
"""

from __future__ import annotations

from fm2plan.core.clearance import Clearance

__all__ = ["formation_options", "smooth_options"]


def smooth_options(mission, clearance: Clearance) -> dict:
    """Keywords of :func:`fm2plan.flight.smooth.smooth` for ``mission``."""
    s = mission.smoothing
    return {
        "height_agl_m": mission.planning_height_m,
        "cell_z_m": mission.terrain.cell_z_m,
        "tube_radius_m": s.tube_radius_m,
        "saturation_m": s.saturation_m,
        "clearance": clearance,
    }


def formation_options(mission, clearance: Clearance) -> dict:
    """Keywords of :func:`fm2plan.flight.formation.formation` for ``mission`` (not ``ends`` nor
    ``progress``)."""
    fo = mission.formation
    return (
        {
            "offsets": mission.planning_offsets,
            "envelope": mission.envelope,
            "min_separation_m": fo.min_separation_m,
            "height_agl_m": mission.planning_height_m,
            "cycle_s": fo.cycle_s,
            "window_m": fo.window_m,
            "cell_z_m": mission.terrain.cell_z_m,
            "saturation_m": mission.smoothing.saturation_m,
            "clearance": clearance,
        }
        | ({"keep_depth": True} if mission.maritime else {})
        | ({"tiling": True} if tiles(mission) else {})
        | ({"track_height": True} if mission.coverage.pattern == "pos" and not mission.maritime else {})
    )


def tiles(mission) -> bool:
    """The followers' swaths tile the ground beside the leader's: ``coverage.pattern: pos`` with
    a multirotor formation flown abreast over land (:func:`fm2plan.mission.sensing.abreast_offsets`;
    :func:`fm2plan.flight.formation.formation` ``tiling``)."""
    offsets = mission.planning_offsets
    lateral = any(float(o[1]) != 0.0 for o in offsets)
    return mission.coverage.pattern == "pos" and lateral and not mission.maritime and not mission.fixed_wing
