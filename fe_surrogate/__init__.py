"""Nonlinear finite-element model, continuation and reduced force law of the
buckling lattice (Crawler's FE layer).

Units (the one statement for the whole FE layer)
------------------------------------------------
Plane strain, every extensive quantity per unit depth: lengths and
displacements in mm, stresses and moduli in MPa (N/mm^2), forces per unit depth
in N/mm, energies per unit depth in N (= J/m = N mm/mm).

Non-dimensional groups
----------------------
L and H: the lattice's width and height, r: the hole radius, mu: the shear
modulus; u_a: compression (the top edge moves down by u_a), u_s: shear (the top
edge moves by u_s along +x relative to the bottom one), delta: opening of the
central hole (> 0 opens it vertically; the work-conjugate opening of a force
pair, `fe_surrogate.fem.bcs`: for a point pair the change of the hole's
top-to-bottom distance, for the force law's spread pair its mean), E: strain
energy per unit depth; F_a, F_s, F_n = dE/du_a, dE/du_s, dE/ddelta: the
work-conjugate forces per unit depth that hold those controls (F_a > 0 resists
compression, F_n > 0 pushes the hole open).

* ``eps = u_a / H``, ``gamma = u_s / H``, ``delta_bar = delta / (2 r)``;
* ``w = E / (mu L^2)``, the reduced potential w(eps, gamma, delta_bar) of
  `fe_surrogate.law` (in the robot's SI terms ``W / (mu L^2 depth)``, W the
  strain energy of the whole depth); its gradient gives the forces:
  ``F_a = (mu L^2 / H) dw/deps``, ``F_s = (mu L^2 / H) dw/dgamma``,
  ``F_n = (mu L^2 / (2 r)) dw/ddelta_bar``;
* ``sigma = F_a / (mu L)``: the compressive force;
* ``F_bar = F / (mu L)``: any other force per unit depth (the hole's force
  pair F_n in particular).

Hyperelastic statics are scale-free: a lattice scaled by s in plane has the
same groups (lengths x s, forces per unit depth x s, energies per unit depth
x s^2). Importing this package is cheap; the FE stack lives in submodules.
"""
