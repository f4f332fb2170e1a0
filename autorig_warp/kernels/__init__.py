"""Warp kernels and functions only (``@wp.kernel`` / ``@wp.func``).

Each Warp module is one compile unit, so kernels are grouped in few modules to
keep the first (cold) run short: ``voxel.py`` for §2, ``thin.py`` for §3.
"""
