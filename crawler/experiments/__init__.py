"""Experiments over the robot: gait sweeps (specs, resumable tables, Dask), and the speed,
stability and time-step accuracy benchmarks.
"""
