"""MuJoCo model of the crawler robot driven by the reduced lattice force law.

Units (the one statement for the robot layers)
----------------------------------------------
SI throughout (MuJoCo): m, kg, s, N, J, Pa. The FE layer's mm and MPa never
cross into it: the only quantities crossing the boundary are the force law's
non-dimensional groups eps, gamma, delta_bar and w (defined in the `fe_surrogate`
package docstring). With the robot lattice's size L = H (m), hole radius r (m),
out-of-plane depth (m) and shear modulus mu (Pa), the energy scale is
``mu L^2 depth`` (J): the lattice's strain energy is ``W = mu L^2 depth w``, its
reactions to compression and shear ``(mu L^2 depth / H) dw/deps`` and ``(mu L^2
depth / H) dw/dgamma`` (N), and the bellow's force pair ``(mu L^2 depth / (2 r))
dw/ddelta_bar`` (N, > 0 opens the hole).

Importing this package is cheap: MuJoCo, numba and the force law load in the
submodules (`crawler.robot.scene`, `crawler.robot.callback`, ...). It never imports the
FE layer; of `fe_surrogate` it uses only `fe_surrogate.law.force_law` and
`fe_surrogate.law.kernel`.
"""
