"""GeoTIFF outputs: ``posterior.tif``, the probability map after this plan's search.

The posterior is what the next search starts from (``probability.raster`` of the next mission):
the input's mass per planning cell times ``1 - POD``, renormalised over all that was not found
(:func:`fm2plan.coverage.outcome.posterior`), written as probability per km² on the planning
grid in its CRS (north up: the grid's ``[ix, iy]`` arrays are flipped to raster rows).
"""

from __future__ import annotations

import numpy as np

__all__ = ["write_posterior", "write_grid_tif"]


def write_grid_tif(path, values: np.ndarray, grid, *, description: str, unit: str) -> None:
    """Write ``values`` (``(nx, ny)`` on ``grid``) as a float32 GeoTIFF in the grid's CRS."""
    import rasterio
    from rasterio.transform import from_origin

    a = np.asarray(values, np.float32).T[::-1]  # rows run south
    west = grid.x0 - 0.5 * grid.cell
    north = grid.y0 + (grid.ny - 0.5) * grid.cell
    with rasterio.open(
        path,
        "w",
        driver="GTiff",
        width=grid.nx,
        height=grid.ny,
        count=1,
        dtype="float32",
        crs=grid.crs,
        transform=from_origin(west, north, grid.cell, grid.cell),
        compress="deflate",
    ) as dst:
        dst.write(a, 1)
        dst.set_band_description(1, description)
        dst.update_tags(1, unit=unit)


def write_posterior(job, search) -> None:
    """``posterior.tif``: the posterior probability per km² of each planning cell."""
    grid = job.result.inputs.terrain.grid
    per_km2 = search.posterior / (grid.cell_area / 1e6)
    write_grid_tif(
        job.stage / "posterior.tif", per_km2, grid, description="posterior probability", unit="1/km2"
    )
