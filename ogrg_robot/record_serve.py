"""Live view of a headless robot PC: rerun's gRPC server and web viewer, hosted by the process running the trials.

The server belongs to a small host recording that lives as long as the command (one trial, or a whole
session); every trial's recorder streams to it with a ``GrpcSink`` beside its file, so a viewer that connects
late still gets every trial from its start (the server buffers them) and sees each one as its own recording.
Both servers bind every interface: the point is to watch from another machine.
"""

from __future__ import annotations

import socket
from dataclasses import dataclass
from types import TracebackType
from typing import TYPE_CHECKING
from urllib.parse import quote

from ogrg_robot.errors import OgrgError

if TYPE_CHECKING:
    import rerun as rr

DEFAULT_PORT = 9876  # rerun's own gRPC port; the web viewer takes the next one
BIND = "0.0.0.0"  # noqa: S104  (remote viewing is the point)
LOOPBACK = "127.0.0.1"


@dataclass(frozen=True)
class LiveView:
    """Where a live view is served: the gRPC port (SDKs and viewers) and the web viewer's port."""

    grpc_port: int
    web_port: int
    host: str  # the name other machines reach this one by

    def grpc_url(self, host: str | None = None) -> str:
        return f"rerun+http://{host or self.host}:{self.grpc_port}/proxy"

    def web_url(self, host: str | None = None) -> str:
        return f"http://{host or self.host}:{self.web_port}/?url={quote(self.grpc_url(host), safe='')}"

    @property
    def sink_url(self) -> str:
        """What this process's recorders stream to."""
        return self.grpc_url(LOOPBACK)

    def describe(self) -> str:
        return (f"live view: open {self.web_url()} in a browser, or run `rerun {self.grpc_url()}` "
                f"(on this PC: {self.grpc_url(LOOPBACK)})")


def _check_free(port: int, what: str) -> None:
    """rerun only logs a busy port and serves nothing: refuse it here, in one line."""
    if not 0 < port < 65535:
        raise OgrgError(f"{what} port {port} is out of range: give --serve-port between 1 and 65534")
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        try:
            probe.bind((BIND, port))
        except OSError as exc:
            raise OgrgError(f"the {what} port {port} is taken ({exc.strerror}): another live view or rerun "
                            f"viewer runs here; pick a free one with --serve-port") from exc


class LiveServer:
    """Serves what this process records, from ``start`` until ``close`` (or leaving the ``with`` block).

    The web viewer (static files) cannot be stopped in rerun's API and lives until the process ends; without
    the gRPC server it shows nothing new.
    """

    def __init__(self, port: int = DEFAULT_PORT, web: bool = True) -> None:
        self.view = LiveView(grpc_port=port, web_port=port + 1, host=socket.gethostname())
        self.web = web
        self._host: rr.RecordingStream | None = None

    def start(self) -> LiveView:
        import rerun as rr

        from ogrg_robot.record import APPLICATION_ID

        _check_free(self.view.grpc_port, "gRPC")
        if self.web:
            _check_free(self.view.web_port, "web viewer")
        self._host = rr.RecordingStream(APPLICATION_ID, recording_id=f"live-{self.view.host}-{self.view.grpc_port}")
        self._host.serve_grpc(grpc_port=self.view.grpc_port)
        self._host.send_recording_name("live view")
        self._host.log("about", rr.TextDocument(
            "Each trial appears as a recording of its own (named by its trial id) as soon as it starts.",
            media_type=rr.MediaType.MARKDOWN), static=True)
        if self.web:
            rr.serve_web_viewer(web_port=self.view.web_port, open_browser=False, connect_to=self.view.sink_url)
        return self.view

    def close(self) -> None:
        """Flush to connected viewers, then stop the gRPC server."""
        if self._host is not None:
            host, self._host = self._host, None
            host.flush()
            host.disconnect()

    def __enter__(self) -> LiveView:
        return self.start()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
