"""`--serve` of `ogrg trial` and `ogrg session run|resume`: the live recording served to other machines.

The address is printed before the first trial; when the command is done the server stays up until the operator
presses Enter (or stdin ends, or Ctrl-C), so a viewer that connected late still gets everything.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Annotated

import typer

from ogrg_robot.record_serve import DEFAULT_PORT, LiveServer

Serve = Annotated[bool, typer.Option(
    "--serve", help="Serve the live recording to other machines (rerun's gRPC server and web viewer) and print "
                    "the address; the server stays up after the run until Enter.")]
ServePort = Annotated[int, typer.Option(
    "--serve-port", metavar="PORT", help="With --serve: the gRPC port; the web viewer takes PORT+1.")]
SERVE_PORT = DEFAULT_PORT


@contextmanager
def serving(serve: bool, port: int) -> Iterator[str | None]:
    """The URL the trials' recorders stream to while inside (None without --serve)."""
    if not serve:
        yield None
        return
    server = LiveServer(port)
    view = server.start()
    typer.echo(view.describe())
    try:
        yield view.sink_url
        keep_serving()
    finally:
        server.close()


def keep_serving() -> None:
    """Wait for Enter (or the end of stdin) before the server goes; Ctrl-C also ends it."""
    typer.echo("still serving the live view: press Enter to stop it")
    try:
        sys.stdin.readline()
    except KeyboardInterrupt:
        pass
    typer.echo("live view stopped")
