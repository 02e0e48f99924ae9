"""The energy comparison report (`python -m crawler report`): the FE assets with their
provenance, the simulated sections, figures and the HTML page.
"""
