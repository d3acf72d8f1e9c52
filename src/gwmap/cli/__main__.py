"""``python -m gwmap.cli`` is the ``gwmap`` command (where no console script is installed)."""

import sys

from . import main

if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
