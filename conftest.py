"""Repository-root conftest: makes the top-level packages importable when the
project is run from a checkout without installation."""
