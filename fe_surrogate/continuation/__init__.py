"""Numerical continuation, stability, bifurcation detection, branch switching and deflation.

Generic: the engine sees only the small `ContinuationProblem` protocol
(`problem.py`) and knows nothing about finite elements.
"""

from fe_surrogate.continuation.arclength import SingularStartError, continuation
from fe_surrogate.continuation.deflation import deflated_newton, find_solutions
from fe_surrogate.continuation.options import ContinuationOptions
from fe_surrogate.continuation.problem import ContinuationProblem
from fe_surrogate.continuation.results import Branch, SpecialPoint
from fe_surrogate.continuation.switching import bifurcation_direction, switch_branch

__all__ = ["Branch", "ContinuationOptions", "ContinuationProblem", "SingularStartError", "SpecialPoint",
           "bifurcation_direction", "continuation", "deflated_newton", "find_solutions", "switch_branch"]
