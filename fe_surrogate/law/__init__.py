"""The reduced force law w(eps, gamma, delta_bar): its numpy-only evaluator and file format
(`force_law`, the one module the robot layers import, with its coefficient bases `basis`), its
compiled kernel, FE sampling (`sampling`), fitting, the fit pipeline and the validation against
direct FE.

Importing this package imports nothing: `fe_surrogate.law.force_law` loads numpy (and `basis`) alone.
"""
