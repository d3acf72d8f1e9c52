"""``python -m gwmap`` is the ``gwmap`` command."""

import sys

from .cli import main

if __name__ == "__main__":
    # main returns the exit code rather than exiting, so pass it on
    sys.exit(main())
