"""Landscape procedures on the FE lattice: the bifurcation landscape, passive nudging and its
cusp, the robot design, active nudging, actuation energy and global switching; their figures.
"""
