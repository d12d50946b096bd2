"""The one entry point: ``forkpilot <command>``.

Each room (``vehicle``, ``bus``, ``vision``, ...) owns a ``cli`` module with a ``register(root)``
function that adds its commands, so rooms never edit this file. Heavy imports (OpenCV, zenoh,
matplotlib) happen inside the commands, which keeps ``forkpilot --help`` fast.
"""

from __future__ import annotations

import importlib
import sys

import typer

from forkpilot import __version__
from forkpilot.errors import ForkpilotError

ROOMS = ("vehicle", "bus", "vision", "sonar", "infrared", "sim", "guidance", "deploy")

app = typer.Typer(
    name="forkpilot",
    help="Perception and guidance stack for industrial trucks (vision, sonar, laser stripe, arbitration).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"forkpilot {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Print the version and exit."),
) -> None:
    """forkpilot: the paper's fork-lift (Mazo et al.) as a modern guidance stack."""


def _register_rooms() -> None:
    for room in ROOMS:
        name = f"forkpilot.{room}.cli"
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name in (name, f"forkpilot.{room}"):
                continue  # room not built yet
            raise
        module.register(app)
    from forkpilot import benchkit

    benchkit.register(app)


_register_rooms()


def main() -> None:
    try:
        app()
    except ForkpilotError as exc:
        typer.echo(f"error: {exc}", err=True)
        sys.exit(exc.exit_code)
    except KeyboardInterrupt:
        typer.echo("interrupted", err=True)
        sys.exit(130)
