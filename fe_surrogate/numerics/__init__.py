"""Generic numerics of the FE layer: sparse direct solves with inertia, Newton's method, JSON records.

Knows nothing about the lattice; `fe_surrogate.fem` and `fe_surrogate.continuation` build on it.
"""
