"""``--live [HOST:PORT]``: the Foxglove SDK's WebSocket server, serving every log the verb
writes as it writes it.

The SDK queues each message for each client in its own threads (a bounded backlog; the
oldest message is dropped when a client falls behind), so logging a row costs the control
loop an encoding and an enqueue whether a viewer is connected, slow, or absent.
"""

from __future__ import annotations

import foxglove

from ..errors import InputError

__all__ = ["LiveServer", "parse_address", "DEFAULT_HOST", "DEFAULT_PORT"]

DEFAULT_HOST, DEFAULT_PORT = "127.0.0.1", 8765  # Foxglove's default connection


def parse_address(text: str | None, what: str = "--live") -> tuple[str, int]:
    """``HOST:PORT``, ``HOST``, ``:PORT`` or ``PORT`` -> (host, port); port 0: any free one."""
    if text is None or text == "":
        return DEFAULT_HOST, DEFAULT_PORT
    host, sep, port_text = text.rpartition(":")
    if not sep:
        host, port_text = ("", text) if text.isdigit() else (text, "")
    host = host.strip("[]") or DEFAULT_HOST
    if port_text == "":
        return host, DEFAULT_PORT
    try:
        port = int(port_text)
    except ValueError:
        raise InputError(f"{what} {text!r}: port {port_text!r} is not a number") from None
    if not 0 <= port <= 65535:
        raise InputError(f"{what} {text!r}: port {port} is not in 0..65535")
    return host, port


class LiveServer:
    """A Foxglove WebSocket server with its own SDK context (the logs' channels join it).

    Parameters
    ----------
    host, port : str, int
        Where to listen (port 0: a free port, see :attr:`port`).
    name : str
        The server's name, shown by the viewer.
    """

    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, *,
                 name: str = "omnimpc") -> None:
        self.context = foxglove.Context()
        try:
            self.server = foxglove.start_server(name=name, host=host, port=port,
                                                context=self.context)
        except Exception as exc:  # the SDK raises its own error type for a bind failure
            raise InputError(f"--live {host}:{port}: cannot listen there: {exc}") from None
        self.host = host

    @property
    def port(self) -> int:
        """The port listened on."""
        return self.server.port

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def close(self) -> None:
        """Stop serving (clients are disconnected)."""
        self.server.stop()

    def __enter__(self) -> LiveServer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
