"""MRU over a serial line (issue 9, part 2), and :func:`open_mru`, which opens the MRU input a URL names.

:class:`MruSerialReceiver` has the interface of the UDP receiver (:class:`helideck.io.mru_udp.MruReceiver`:
``poll(now)``, ``current(now)``, ``counts``, ``close()``, a context manager) and shares its decoding and
classification (:class:`helideck.io.mru_udp.MruInput`). The port is opened with pyserial, non-blocking
(``timeout=0``); each :meth:`~MruSerialReceiver.poll` reads what ``in_waiting`` reports and feeds it to the
codec's resynchronising stream decoder, which keeps a partial frame for the next poll (a serial line
has no datagram boundaries: frames arrive split anywhere and garbage between frames is skipped).

Baud rates (``docs/serial_protocols.md``): a TSS1 frame is 27 bytes (270 bits at 8N1), an EM3000 frame
10 bytes (100 bits). 9600 baud carries TSS1 up to 35 Hz and EM3000 up to 96 Hz; 19200 baud (the
default here) TSS1 up to 71 Hz. The MRU and this port must agree; the line gives no way to detect a
wrong rate other than the decoder rejecting everything (``counts.rejected_bytes`` grows, no samples).
"""

from __future__ import annotations

import math
from urllib.parse import parse_qs, urlsplit

from helideck.errors import ParameterError
from helideck.io.mru_udp import FORMATS, Classified, MruInput, MruReceiver

__all__ = ["MruSerialReceiver", "open_mru", "DEFAULT_BAUD"]

#: Default line rate [baud]: carries 50 Hz TSS1 (13.5 kbit/s) and 100 Hz EM3000 (10 kbit/s).
DEFAULT_BAUD = 19200


class MruSerialReceiver(MruInput):
    """Serial MRU input: 8N1 at ``baudrate``, no flow control; thresholds as :class:`~helideck.io.mru_udp.MruInput`.

    Parameters
    ----------
    port : str
        Device (``/dev/ttyUSB0``, ``/dev/pts/3``, ``COM3``).
    fmt : {"tss1", "em3000"}
    baudrate : int
        Line rate [baud].

    Raises
    ------
    ParameterError
        A bad format, threshold or baud rate, or a port that cannot be opened (named with the reason).
    """

    def __init__(self, port: str, fmt: str = "tss1", baudrate: int = DEFAULT_BAUD, *, stale_s: float = 0.1,
                 frozen_n: int = 10, max_angle_rad: float = math.radians(45.0), max_heave_m: float = 20.0) -> None:
        import serial

        super().__init__(fmt, stale_s=stale_s, frozen_n=frozen_n, max_angle_rad=max_angle_rad, max_heave_m=max_heave_m)
        if isinstance(baudrate, bool) or int(baudrate) != baudrate or baudrate <= 0:
            raise ParameterError("baudrate", baudrate, "a positive integer [baud]")
        self.port = str(port)
        self.baudrate = int(baudrate)
        self._serial_exc = (serial.SerialException, OSError)
        try:
            self._ser = serial.Serial(self.port, self.baudrate, bytesize=8, parity="N", stopbits=1, timeout=0,
                                      xonxoff=False, rtscts=False)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise ParameterError("port", self.port, "a serial device that can be opened", detail=str(exc)) from None

    def poll(self, now: float) -> list[Classified]:
        """Read every byte pending on the port; the classified samples (receive time ``now``).

        A read error (the device went away) is counted in ``counts.read_errors`` and reads as no data:
        the input then turns STALE through :meth:`current`.
        """
        out: list[Classified] = []
        for _ in range(64):  # bounded: a port that keeps delivering cannot hold the control tick
            try:
                n = self._ser.in_waiting
                if n <= 0:
                    break
                data = self._ser.read(n)
            except self._serial_exc:
                self.counts.read_errors += 1
                break
            if not data:
                break
            self.counts.datagrams += 1
            out.extend(self._ingest(data, now, datagram=False))
        return out

    def close(self) -> None:
        self._ser.close()

    def __enter__(self) -> "MruSerialReceiver":
        return self


def open_mru(url: str, fmt: str = "tss1", **kw) -> MruInput:
    """Open the MRU input named by ``url``.

    Parameters
    ----------
    url : str
        ``udp://HOST:PORT`` (an empty host binds every interface), ``serial:///dev/ttyX?baud=19200``
        or ``serial:DEVICE`` (``serial:/dev/ttyUSB0``, ``serial:COM3``; the ``baud`` query is optional).
    fmt : {"tss1", "em3000"}
    **kw
        The receivers' thresholds (``stale_s``, ``frozen_n``, ``max_angle_rad``, ``max_heave_m``) and,
        for serial, ``baudrate`` (which a ``baud`` query must then agree with).

    Returns
    -------
    MruReceiver or MruSerialReceiver

    Raises
    ------
    ParameterError
        A URL that is none of these forms (named), an unknown format or a bad threshold.
    """
    if not isinstance(url, str):
        raise ParameterError("url", url, "a string: udp://HOST:PORT or serial:DEVICE[?baud=N]")
    if fmt not in FORMATS:
        raise ParameterError("format", fmt, "one of " + ", ".join(FORMATS))
    try:
        u = urlsplit(url)
        port = u.port if u.scheme == "udp" else None
    except ValueError as exc:
        raise ParameterError("url", url, "udp://HOST:PORT or serial:DEVICE[?baud=N]", detail=str(exc)) from None
    if u.scheme == "udp":
        if u.path not in ("", "/") or u.query or u.fragment or port is None or u.username or u.password:
            raise ParameterError("url", url, "udp://HOST:PORT (a port in 0..65535, nothing after it)")
        try:
            return MruReceiver(fmt, u.hostname or "0.0.0.0", port, **kw)
        except OSError as exc:
            raise ParameterError("url", url, "a local address and port that can be bound", detail=str(exc)) from None
    if u.scheme == "serial":
        if u.netloc or not u.path or u.fragment or u.path == "/":
            raise ParameterError("url", url, "serial:///dev/DEVICE[?baud=N] or serial:DEVICE (a local device)")
        try:
            q = parse_qs(u.query, keep_blank_values=True, strict_parsing=bool(u.query))
        except ValueError:
            raise ParameterError("url", url, "a query of the form ?baud=N") from None
        if set(q) - {"baud"} or any(len(v) != 1 for v in q.values()):
            raise ParameterError("url", url, "no query but one ?baud=N")
        if "baud" in q:
            b = q["baud"][0]
            if not b.isdigit() or int(b) <= 0:
                raise ParameterError("url", url, "?baud= a positive integer")
            if "baudrate" in kw and int(kw["baudrate"]) != int(b):
                raise ParameterError("baudrate", kw["baudrate"], f"the URL's baud = {b} (or left out)")
            kw["baudrate"] = int(b)
        return MruSerialReceiver(u.path, fmt, **kw)
    raise ParameterError("url", url, "udp://HOST:PORT or serial:DEVICE[?baud=N]")

