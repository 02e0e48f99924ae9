"""MuJoCo model of the crawler robot driven by the reduced lattice force law.

Importing this package is cheap: MuJoCo, numba and the force law load in the
submodules (`crawler.robot.scene`, `crawler.robot.callback`, ...). It never imports the
FE layer; of `fe_surrogate` it uses only `force_law` and `force_law_kernel`.
"""
