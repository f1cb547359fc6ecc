"""Which CAN bus to open: one ``--can SPEC`` flag, or python-can's own configuration.

``SPEC`` is one of::

    virtual[:CHANNEL]            the in-memory bus of one process (``memory_bus``; default
                                 channel "exo"); python-can's own threaded ``virtual`` bus is
                                 CAN_INTERFACE=virtual
    socketcan:CHANNEL            Linux SocketCAN, e.g. socketcan:vcan0 or socketcan:can0
    socketcand:HOST:PORT[:CH]    a socketcand server, or this project's ``exo bus-hub``
                                 (python-can's client, batching: ``socketcand_batching``)
    serve:HOST:PORT              be the hub: serve the socketcand protocol on HOST:PORT (port
                                 0: any free one) and take part in the bus
                                 (``socketcand_server``; ``exo hil`` in ``exo run``)

Without the flag, python-can's conventions apply: the ``CAN_INTERFACE``, ``CAN_CHANNEL``,
``CAN_BITRATE`` and ``CAN_CONFIG`` environment variables, then its configuration files.
"""

from __future__ import annotations

import contextlib
from typing import Any

import can

DEFAULT_VIRTUAL_CHANNEL = "exo"
MEMORY_INTERFACE = "exo_memory"  # firmware_py.canbus.memory_bus, a python-can plugin interface
SOCKETCAND_INTERFACE = "exo_socketcand"  # firmware_py.canbus.socketcand_batching
SERVER_INTERFACE = "exo_socketcand_server"  # firmware_py.canbus.socketcand_server
DEFAULT_SOCKETCAND_CHANNEL = "can0"


class TransportError(ValueError):
    """A bus specification that cannot be used."""


def parse_can_spec(spec: str) -> dict[str, Any]:
    """python-can ``Bus`` keyword arguments for a ``--can`` value."""
    kind, _, rest = spec.partition(":")
    if kind == "virtual":
        return {"interface": MEMORY_INTERFACE, "channel": rest or DEFAULT_VIRTUAL_CHANNEL}
    if kind == "socketcan":
        if not rest:
            raise TransportError("socketcan needs a channel: socketcan:vcan0")
        return {"interface": "socketcan", "channel": rest}
    if kind in ("socketcand", "serve"):
        parts = rest.split(":")
        if len(parts) not in (2, 3) or not parts[0]:
            raise TransportError(f"{kind} needs a host and a port: {kind}:127.0.0.1:29536")
        try:
            port = int(parts[1])
        except ValueError:
            raise TransportError(f"{kind} port {parts[1]!r} is not a number") from None
        lowest = 0 if kind == "serve" else 1  # a server may take any free port
        if not lowest <= port < 65536:
            raise TransportError(f"{kind} port {port} is out of range")
        channel = parts[2] if len(parts) == 3 else DEFAULT_SOCKETCAND_CHANNEL
        if kind == "serve":
            # "listen_port": python-can refuses a "port" of 0 (any free one) in any config
            return {"interface": SERVER_INTERFACE, "host": parts[0], "listen_port": port}
        return {
            "interface": SOCKETCAND_INTERFACE,
            "host": parts[0],
            "port": port,
            "channel": channel,
            "tcp_tune": True,
        }
    raise TransportError(
        f"unknown bus {spec!r}: use virtual[:CHANNEL], socketcan:CHANNEL, "
        "socketcand:HOST:PORT or serve:HOST:PORT"
    )


def bus_config(spec: str | None) -> dict[str, Any]:
    """The flag when given, else python-can's environment and configuration files."""
    if spec:
        return parse_can_spec(spec)
    config = dict(can.util.load_config())
    if "interface" not in config:
        raise TransportError(
            "no CAN bus given: pass --can SPEC or set CAN_INTERFACE and CAN_CHANNEL"
        )
    return config


def describe(config: dict[str, Any]) -> str:
    if config["interface"] in ("socketcand", SOCKETCAND_INTERFACE):
        return f"socketcand:{config['host']}:{config['port']}"
    if config["interface"] == SERVER_INTERFACE:
        return f"serve:{config['host']}:{config['listen_port']}"
    return f"{config['interface']}:{config.get('channel', '')}"


def open_bus(spec: str | None, **extra: Any) -> can.BusABC:
    """Open the bus; errors from the interface become a ``TransportError`` naming it."""
    config = {**bus_config(spec), **extra}
    try:
        return can.Bus(**config)
    except (OSError, can.CanError, TimeoutError) as exc:
        raise TransportError(f"cannot open {describe(config)}: {exc}") from None


def close_bus(bus: can.BusABC, timeout_s: float = 2.0) -> None:
    """Shut a bus down without losing the frames this side already sent.

    Over TCP (socketcand, the hub) closing a socket whose receive buffer still holds frames
    makes the kernel reset the connection, and the reset discards what the peer had received
    but not yet read: the last frames of a run, an NMT Stop among them. An orderly close sends
    FIN after the last frame (``shutdown(SHUT_WR)``) and reads until the peer closes too.
    python-can's socketcand bus has no API for that, so its socket is reached through the
    attribute it keeps (name-mangled ``__socket``); other interfaces simply shut down.
    """
    flush = getattr(bus, "flush", None)
    if flush is not None:
        with contextlib.suppress(can.CanError):
            flush()  # frames a batching client still holds
    sock = getattr(bus, "_SocketCanDaemonBus__socket", None)
    if sock is not None:
        import socket
        import time

        try:
            sock.shutdown(socket.SHUT_WR)
            sock.settimeout(0.1)
            deadline = time.monotonic() + timeout_s
            while time.monotonic() < deadline:
                try:
                    if not sock.recv(65536):
                        break  # the peer has read everything and closed
                except TimeoutError:
                    continue
        except OSError:
            pass  # the peer is already gone: nothing is left to deliver
    bus.shutdown()
