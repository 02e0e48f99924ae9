"""Open-loop gaits: their definitions (data, derived from a force law) and running them on
the gymnasium env with per-cycle metrics. Sits above `envs`.
"""
