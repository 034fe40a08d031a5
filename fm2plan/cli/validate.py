"""``fm2plan validate``: check a mission file and print a summary."""

from __future__ import annotations

import typer

from fm2plan.cli import options as opt
from fm2plan.cli.group import app


@app.command()
def validate(
    mission: str = opt.MISSION,
    print_output_dir: bool = typer.Option(
        False, "--print-output-dir", help="Print only the resolved output folder."
    ),
):
    """Check a mission file and print a summary (exit 1 with the field named if it is invalid)."""
    from fm2plan.coverage.sensors import lane_spacing_of, route_spacing_of
    from fm2plan.mission import load_mission
    from fm2plan.plan.team import check_on_dem

    m = load_mission(mission)
    check_on_dem(m)
    if print_output_dir:
        typer.echo(str(m.output.dir))
        return
    src = m.terrain.dem if m.terrain.dem is not None else f"flat {m.terrain.flat:g} m"
    typer.echo(f"mission {m.name}: ok")
    typer.echo(f"  terrain: {src}, cell {m.terrain.cell_m:g} m, z cell {m.terrain.cell_z_m:g} m")
    if m.terrain.dem is not None:
        from fm2plan.inputs.units import dem_vertical_unit

        unit = dem_vertical_unit(m.terrain.dem)  # the header only: no band is read
        unit = "metres" if unit == "metre" else f"{unit} (converted to metres)"
    else:
        unit = "metres (flat)"
    sea = m.terrain.sea_level_m
    sea = "off" if sea is None else f"{sea:g} m"
    nodata = "" if m.terrain.nodata == "error" else ", nodata cells are the sea"
    typer.echo(f"  heights: {unit}, sea level {sea}{nodata}")
    if m.maritime:
        typer.echo(
            f"  lane: {lane_spacing_of(m):.1f} m, a ship on the surface "
            f"({m.surface.coast_clearance_m:g} m from the coast, turn radius {m.flight.turn_radius_m:g} m)"
        )
        bands = sorted({(f.min_depth_m, f.seabed_clearance_m) for f in m.follower_vehicles})
        typer.echo(
            f"  formation: {m.formation.shape} ({len(m.offsets)} underwater followers, depth band: "
            + "; ".join(f"{d:g} m below the surface, {c:g} m over the seabed" for d, c in bands)
            + f"), {m.envelope.max_speed_mps:.2f} m/s"
        )
    else:
        typer.echo(f"  lane: {lane_spacing_of(m):.1f} m, flight {m.flight.height_agl_m:g} m AGL")
        typer.echo(f"  formation: {m.formation.shape} ({len(m.offsets)} followers)")
    for line in _sorties_and_airspace(m):
        typer.echo(line)
    if m.coverage.pattern != "paper":  # the paper's summary is the one from before the key
        route = route_spacing_of(m)
        typer.echo(f"  pattern: {m.coverage.pattern}, the formation's lanes {route:.1f} m apart")
    typer.echo(f"  output: {m.output.dir}")


def _sorties_and_airspace(m) -> list[str]:
    """Summary lines of the launch site, the battery, the landing and the airspace."""
    out = []
    if m.launch is not None:
        lon, lat = m.launch.at
        land = (
            "at the launch site" if m.landing.at is None else f"at ({m.landing.at[0]:g}, {m.landing.at[1]:g})"
        )
        out.append(f"  launch: ({lon:g}, {lat:g}) (lon, lat); landing {land}, {m.landing.mode}")
        e = m.flight.endurance_s
        out.append(
            "  endurance: one sortie (no flight.endurance_s)"
            if e is None
            else f"  endurance: {e:g} s per sortie"
        )
        out.append(
            f"  transit: {m.transit.mode}"
            + ("" if m.transit.altitude_m is None else f" at {m.transit.altitude_m:g} m")
        )
    a = m.airspace
    if a.ceiling_agl_m is not None or a.no_fly is not None or a.obstacles is not None:
        parts = []
        if a.ceiling_agl_m is not None:
            parts.append(f"ceiling {a.ceiling_agl_m:g} m AGL")
        if a.no_fly is not None:
            parts.append(f"no-fly zones {a.no_fly.name}")
        if a.obstacles is not None:
            parts.append(f"obstacles {a.obstacles.name}")
        out.append("  airspace: " + ", ".join(parts))
    return out
