"""``python -m harvest.cli``: the same as the ``harvest`` command."""

from harvest.cli import app

app()
