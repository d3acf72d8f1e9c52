"""The ``gwmap`` command line (typer + rich).

The CLI holds no logic: it parses options in the engineer's units, calls the
library, and prints. Data go to stdout (tables, ``--json``), progress and
diagnostics to stderr.

Exit codes
----------
0  success
1  internal error (a bug: the message asks for a report; ``GWMAP_DEBUG=1``
   shows the traceback)
2  bad input: every :class:`~gwmap.errors.GwmapError` and every usage error
   becomes one line ``error: <message>`` on stderr, never a traceback; so
   does a MemoryError (``error: not enough memory for ...``)
130  interrupted (Ctrl-C); ``simulate``/``run``/``demo`` can continue with
   ``--resume``

Heavy modules (numba kernels, matplotlib) are imported inside the commands so
that ``gwmap --help`` and the physics commands start quickly.

Layout
------
``_common``  the typer ``app``, printing, progress, shared options, :func:`main`
``physics``  ``dispersion``, ``directivity``
``info``     ``scenarios``
``run``      ``simulate``, ``run``, ``map``, ``demo``
``ingest``   ``import``
``calibrate`` ``calibrate``
``mfmc``     ``export-mfmc``
``explore``  ``explore``
"""

from __future__ import annotations

from ._common import app, main

# Each command module registers its commands on ``app`` (``@app.command()``) when
# it is imported; ``gwmap --help`` lists them in the order of these imports. A new
# command group (``gwmap suite``, ``gwmap import``, ...) goes in its own module here,
# either with ``@app.command()`` or as a sub-app (``sub = typer.Typer(...)``;
# ``app.add_typer(sub, name="suite")``), and is imported below.
# isort: off  (the order is the order of the commands in --help)
from . import physics  # noqa: F401
from . import info  # noqa: F401
from . import run  # noqa: F401
from . import ingest  # noqa: F401
from . import calibrate  # noqa: F401
from . import mfmc  # noqa: F401
from . import explore  # noqa: F401
# isort: on
from .run import DEMO_OUT, DEMO_SCENARIO

__all__ = ["app", "main", "DEMO_SCENARIO", "DEMO_OUT"]
