"""Nonlinear finite-element model, continuation and reduced force law of the
buckling lattice (Crawler's FE layer).

Units throughout the FE layer: lengths in mm, stresses and moduli in MPa
(N/mm^2), forces per unit depth in N/mm, energies per unit depth in N (= J/m).
Importing this package is cheap; the FE stack lives in submodules.
"""
