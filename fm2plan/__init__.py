"""fm2plan: search-and-rescue coverage planning for UAV formations with Fast Marching Square.

The public names are loaded lazily so that ``import fm2plan`` (and ``fm2plan --help``) stays fast
and compiles no kernel.
"""

from __future__ import annotations

__version__ = "0.1.0"

_LAZY = {
    "travel_time": ("fm2plan.numerics.fmm", "travel_time"),
    "distance": ("fm2plan.numerics.fmm", "distance"),
    "levelset_distance": ("fm2plan.numerics.levelset", "distance"),
    "levelset_travel_time": ("fm2plan.numerics.levelset", "travel_time"),
    "fm2_path": ("fm2plan.numerics.fm2", "plan"),
    "load_mission": ("fm2plan.mission", "load_mission"),
    "Fm2planError": ("fm2plan.errors", "Fm2planError"),
}

__all__ = ["__version__", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        module, attr = _LAZY[name]
        return getattr(importlib.import_module(module), attr)
    raise AttributeError(f"module 'fm2plan' has no attribute {name!r}")
