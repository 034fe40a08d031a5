"""Numba kernels. Nothing here validates or allocates on behalf of users: see ``fm2plan.numerics.fmm``.

Importing this package does not compile anything; kernels compile (or load from the on-disk
cache) on first call.
"""
