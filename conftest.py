"""Repository-root conftest: makes the top-level packages importable when the
project is run from a checkout without installation, and runs the tests with
one BLAS thread, as the command line does (see `fe_surrogate.cli`)."""
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
