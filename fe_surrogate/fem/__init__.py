"""The finite-element model of the lattice: geometry -> mesh -> element -> material ->
assembly -> constraints and boundary conditions -> one built model, and the lattice as a
continuation problem (`lattice_problem`). Units: the `fe_surrogate` package docstring.
"""
