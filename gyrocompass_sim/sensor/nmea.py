"""NMEA 0183 heading sentences and a UDP sender (ROS-free).

Sentences (talker ``HE``, gyrocompass), each ``$...*hh<CR><LF>`` with the XOR checksum of the
characters between ``$`` and ``*``:

- ``$HEHDT,<heading>,T``: true heading [deg], sent only while the heading is valid;
- ``$HETHS,<heading>,<mode>``: true heading with mode indicator, ``S`` (simulator) when valid,
  ``V`` (data not valid) when the inputs are stale or invalid;
- ``$HEROT,<rate>,<status>``: rate of turn [deg/min], negative to port, status ``A`` or ``V``.
"""

from __future__ import annotations

import math
import re
import socket
import threading
from functools import reduce
from typing import Any

from ..core.params import ParameterError

DEFAULT_PORT = 10110
"""The port chart plotters (OpenCPN and others) listen on for NMEA over UDP."""


def checksum(body: str) -> str:
    """Two hex digits: XOR of the characters of ``body`` (between ``$`` and ``*``)."""
    return f"{reduce(lambda acc, ch: acc ^ ord(ch), body, 0):02X}"


def sentence(*fields: str) -> str:
    """``$`` + comma-joined fields + ``*`` + checksum + CRLF."""
    body = ",".join(fields)
    return f"${body}*{checksum(body)}\r\n"


def _heading_field(heading_deg: float | None) -> str:
    if heading_deg is None or not math.isfinite(heading_deg):
        return ""
    value = round(heading_deg % 360.0, 2) % 360.0  # 359.996 -> 0.00, never 360.00
    return f"{value:.2f}"


def hdt(heading_deg: float) -> str:
    """``$HEHDT``: true heading [deg]."""
    return sentence("HEHDT", _heading_field(heading_deg), "T")


def ths(heading_deg: float | None, mode: str) -> str:
    """``$HETHS``: true heading [deg] (None: empty field) with mode indicator (A, E, M, S or V)."""
    if mode not in ("A", "E", "M", "S", "V"):
        raise ValueError(f"THS mode = {mode!r} is not one of A, E, M, S, V")
    return sentence("HETHS", _heading_field(heading_deg), mode)


def rot(rate_deg_min: float | None, valid: bool) -> str:
    """``$HEROT``: rate of turn [deg/min], negative when the bow turns to port."""
    field = "" if rate_deg_min is None or not math.isfinite(rate_deg_min) else f"{rate_deg_min:.1f}"
    return sentence("HEROT", field, "A" if valid else "V")


def heading_sentences(heading: float | None, rate_of_turn: float | None, valid: bool) -> list[str]:
    """HDT (only when valid), THS and ROT for a heading [rad, clockwise from North] and a rate of
    turn [rad/s, positive to starboard]; None before the compass has a heading."""
    heading_deg = None if heading is None else math.degrees(heading)
    rate = None if rate_of_turn is None else math.degrees(rate_of_turn) * 60.0
    out = [hdt(heading_deg)] if valid and heading_deg is not None else []
    out.append(ths(heading_deg, "S" if valid and heading_deg is not None else "V"))
    out.append(rot(rate, valid and rate is not None))
    return out


def parse_target(text: str) -> tuple[str, int] | None:
    """``host:port`` -> (host, port); empty -> None (off). Raises :class:`ParameterError`."""
    text = text.strip()
    if not text:
        return None
    host, sep, port_text = text.rpartition(":")
    if not sep or not host:
        raise ParameterError(
            f"nmea_udp = {text!r} is not host:port (e.g. 127.0.0.1:{DEFAULT_PORT}); empty = off"
        )
    try:
        port = int(port_text)
    except ValueError:
        raise ParameterError(
            f"nmea_udp = {text!r}: port {port_text!r} is not an integer in [1, 65535]"
        ) from None
    if not 1 <= port <= 65535:
        raise ParameterError(f"nmea_udp = {text!r}: port {port} is outside the allowed range [1, 65535]")
    host = host.strip("[]")
    if not _HOST.fullmatch(host):
        raise ParameterError(
            f"nmea_udp = {text!r}: host {host!r} is not an IP address or a host name (ASCII letters, digits, "
            "'-', '.')"
        )
    return host, port


_HOST = re.compile(r"[A-Za-z0-9](?:[A-Za-z0-9.\-]{0,252})|[0-9A-Fa-f:.]+")
"""A host name (RFC 1123 letters, digits, '-', '.') or an IPv4/IPv6 address: ASCII only."""
RESOLVE_RETRY_S = 5.0
"""A failed name lookup is retried this often, in the background."""


class UdpSender:
    """Sends each sentence as one UDP datagram to ``host:port``; errors are counted, never raised.

    The host name is resolved once, in a background thread (and again there after a failure, every
    :data:`RESOLVE_RETRY_S`), never on the caller's thread: a DNS server that never answers delays no
    heading. Until the name is resolved, sentences are dropped and counted as errors.
    """

    def __init__(self, target: str) -> None:
        parsed = parse_target(target)
        if parsed is None:
            raise ParameterError("nmea_udp is empty: no UDP target")
        self.target = parsed
        self.sent = 0
        self.errors = 0
        self.last_error = ""
        self._address: tuple[int, tuple[Any, ...]] | None = None  # (family, sockaddr) once resolved
        self._sockets: dict[int, socket.socket] = {}
        self._closed = threading.Event()
        self._resolver = threading.Thread(target=self._resolve_loop, name="nmea-resolve", daemon=True)
        self._resolver.start()

    def _resolve_loop(self) -> None:
        host, port = self.target
        while not self._closed.is_set():
            try:
                info = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
                family, _, _, _, sockaddr = info[0]
                self._address = (family, sockaddr)
                return
            except (OSError, UnicodeError) as error:
                self.last_error = f"cannot resolve {host}: {error}"
                self._closed.wait(RESOLVE_RETRY_S)

    @property
    def resolved(self) -> bool:
        """The target's address is known."""
        return self._address is not None

    def send(self, sentences: list[str]) -> None:
        """Send the sentences (ASCII); never blocks on a name lookup."""
        address = self._address
        if address is None:
            self.errors += len(sentences)
            return
        family, sockaddr = address
        sock = self._sockets.get(family)
        if sock is None:
            sock = self._sockets[family] = socket.socket(family, socket.SOCK_DGRAM)
            sock.setblocking(False)
        for text in sentences:
            try:
                sock.sendto(text.encode("ascii"), sockaddr)
                self.sent += 1
            except (OSError, UnicodeError) as error:  # e.g. unreachable: keep running, report it
                self.errors += 1
                self.last_error = str(error)

    def close(self) -> None:
        """Stop the resolver and close the sockets."""
        self._closed.set()
        for sock in self._sockets.values():
            sock.close()
        self._sockets.clear()
