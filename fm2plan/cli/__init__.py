"""The ``fm2plan`` command line (Typer). Thin: each command parses options and calls the library.

Heavy modules (numpy, numba, rasterio, scikit-learn) are imported inside the commands so that
``fm2plan --help`` stays fast and compiles nothing.
"""

from __future__ import annotations

from fm2plan.cli.app import app, main

__all__ = ["app", "main"]
