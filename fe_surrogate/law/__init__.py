"""The reduced force law w(eps, gamma, delta_bar): its numpy-only evaluator and file format
(`force_law`, with its coefficient bases `basis`), its compiled kernel (`kernel`), the one
equilibrium solver of the reduced law (`equilibrium`: rest states, paths under load, stability) —
the robot layers import these three and nothing else of the FE layer — FE sampling (`sampling`),
fitting (`fit`), the fit pipeline and the validation against direct FE.

Importing this package imports nothing: `fe_surrogate.law.force_law` loads numpy (and `basis`) alone.
"""
