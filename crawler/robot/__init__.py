"""The robot model: parameters, the force law in the scene and its states, the MJCF, the
compiled lattice callback and the energy ledger. The layer `envs` builds on; it never
imports `envs`, the gaits, experiments or the report.
"""
