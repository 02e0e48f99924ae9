"""Reduced dynamics of the lattice from FE: consistent mass, material damping, Guyan
reduction on the force law's coordinates and modal analysis at the gaits' stance states."""
