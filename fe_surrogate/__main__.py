"""``python -m fe_surrogate``: see `fe_surrogate.cli`."""
import sys

from .cli import main

sys.exit(main())
