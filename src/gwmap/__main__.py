"""``python -m gwmap`` is the ``gwmap`` command."""

from .cli import main

if __name__ == "__main__":
    main()
