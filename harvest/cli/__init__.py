"""The ``harvest`` command line (typer): parse, call one library function, print. No logic here.

Library modules are imported inside each command so ``harvest --help`` and the torch-free
runtime commands start fast. Every user error is a ``HarvestError``: one ``error:`` line on
stderr and exit status 2; ``HARVEST_DEBUG=1`` shows the traceback instead.
"""

# common first: it sets the OpenMP default before anything imports torch. Each command module
# registers its commands on the groups when imported, in this order (the order `--help` lists).
from harvest.cli.common import app
from harvest.cli import runtime, data, srrnet, classifiers, export, benchmark  # noqa: F401  (registration order)

__all__ = ["app"]
