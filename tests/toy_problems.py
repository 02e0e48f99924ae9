"""Analytic problems shared by the continuation tests."""
import numpy as np
import scipy.sparse as sp


class Bratu:
    """-u'' - lam e^u = 0 by central differences on N interior points of (0, 1) (sparse).

    Sign chosen so that dR/du = K - lam diag(e^u) is positive definite on the stable lower branch.
    """

    def __init__(self, n=40):
        h = 1.0 / (n + 1)
        self.K = sp.diags([-np.ones(n - 1), 2 * np.ones(n), -np.ones(n - 1)], [-1, 0, 1], format="csr") / h**2

    def residual(self, u, lam):
        return self.K @ u - lam * np.exp(u)

    def linearize(self, u, lam):
        e = np.exp(u)
        return self.K @ u - lam * e, (self.K - sp.diags(lam * e)).tocsr(), -e

    def monitor(self, u, lam):
        return {"u_max": float(u.max())}
