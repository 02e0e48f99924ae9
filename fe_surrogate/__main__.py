"""``python -m fe_surrogate``: see `fe_surrogate.cli`."""
import sys

from fe_surrogate.cli import main

sys.exit(main())
