"""The ``vibrack`` command line (Typer): every command a thin call into the modules.

A user's mistake (a missing file, a bad option) prints one line starting with
``error:`` and exits with status 2; a bad record inside a batch file becomes a failed
result line and the batch goes on.  Commands live beside the part they drive, and are
listed in the order of the data flow: geometry, simulator, detector, pipeline, server.
"""

# ruff: noqa: I001 - the import order is the order of the commands in --help
import typer

from vibrack import __version__
from vibrack.cli.core import app, fail, main, user_errors
from vibrack.cli import geometry  # noqa: F401
from vibrack.cli import sim  # noqa: F401
from vibrack.cli import detect  # noqa: F401
from vibrack.cli import adapt  # noqa: F401
from vibrack.cli import pipeline  # noqa: F401
from vibrack.cli import server  # noqa: F401
from vibrack.cli import site  # noqa: F401
from vibrack.cli import admin  # noqa: F401
from vibrack.cli import looks  # noqa: F401


@app.command()
def version() -> None:
    """Print the version."""
    typer.echo(__version__)


__all__ = ["app", "fail", "main", "user_errors"]
