"""MRU over a serial line (issue 9, part 2), and :func:`open_mru`, which opens the MRU input a URL names.

:class:`MruSerialReceiver` has the interface of the UDP receiver (:class:`helideck.io.mru_udp.MruReceiver`:
``poll(now)``, ``current(now)``, ``counts``, ``close()``, a context manager) and shares its decoding and
classification (:class:`helideck.io.mru_udp.MruInput`). The port is opened with pyserial, non-blocking
(``timeout=0``); each :meth:`~MruSerialReceiver.poll` reads what ``in_waiting`` reports, at most
``max_bytes_per_poll`` bytes (the rest waits in the driver's buffer for the next poll, so a port that
keeps delivering cannot hold the control tick; ``counts.poll_limited`` counts the polls that hit the
bound), and feeds it to the codec's resynchronising stream decoder, which keeps a partial frame for the
next poll (a serial line has no datagram boundaries: frames arrive split anywhere and garbage between
frames is skipped).

Baud rates (``docs/serial_protocols.md``): a TSS1 frame is 27 bytes (270 bits at 8N1), an EM3000 frame
10 bytes (100 bits). 9600 baud carries TSS1 up to 35 Hz and EM3000 up to 96 Hz; 19200 baud (the
default here) TSS1 up to 71 Hz. The MRU and this port must agree; the line gives no way to detect a
wrong rate other than the decoder rejecting everything (``counts.rejected_bytes`` grows, no samples).
"""

from __future__ import annotations

from urllib.parse import parse_qs, urlsplit

from helideck.errors import ParameterError
from helideck.io.mru_udp import FORMATS, Classified, MruInput, MruReceiver, _check_count

__all__ = ["MruSerialReceiver", "open_mru", "DEFAULT_BAUD", "DEFAULT_MAX_BYTES_PER_POLL"]

#: Default line rate [baud]: carries 50 Hz TSS1 (13.5 kbit/s) and 100 Hz EM3000 (10 kbit/s).
DEFAULT_BAUD = 19200

#: Bytes one poll reads at most: 512 bytes decode in about 1 ms (19 TSS1 or 51 EM3000 frames, ~25-80 us
#: a frame), a fifth of the runtime's 5 ms tick, and are 9x what 115200 baud delivers in a tick
#: (58 bytes; 19200 baud: 10), so a normal line is never held back and a backlog drains in a few ticks.
DEFAULT_MAX_BYTES_PER_POLL = 512


class MruSerialReceiver(MruInput):
    """Serial MRU input: 8N1 at ``baudrate``, no flow control; thresholds as :class:`~helideck.io.mru_udp.MruInput`.

    Parameters
    ----------
    port : str
        Device (``/dev/ttyUSB0``, ``/dev/pts/3``, ``COM3``).
    fmt : {"tss1", "em3000"}
    baudrate : int
        Line rate [baud].
    max_bytes_per_poll : int
        Bytes one :meth:`poll` reads at most (:data:`DEFAULT_MAX_BYTES_PER_POLL`).
    **thresholds
        As :class:`~helideck.io.mru_udp.MruInput` (``stale_s``, ``frozen_n``, ``max_angle_rad``,
        ``max_heave_m``, ``max_rate_rad_s``, ``max_heave_rate_m_s``, ``nominal_period_s``).

    Raises
    ------
    ParameterError
        A bad format, threshold or baud rate, or a port that cannot be opened (named with the reason).
    """

    def __init__(self, port: str, fmt: str = "tss1", baudrate: int = DEFAULT_BAUD, *,
                 max_bytes_per_poll: int = DEFAULT_MAX_BYTES_PER_POLL, **thresholds) -> None:
        import serial

        super().__init__(fmt, **thresholds)
        self.max_bytes_per_poll = _check_count("max_bytes_per_poll", max_bytes_per_poll)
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
        """Read the bytes pending on the port, at most ``max_bytes_per_poll``; the classified samples
        (receive time ``now``).

        A read error (the device went away) is counted in ``counts.read_errors`` and reads as no data:
        the input then turns STALE through :meth:`current`.
        """
        out: list[Classified] = []
        left = self.max_bytes_per_poll
        limited = True  # unless the port runs dry first
        for _ in range(64):  # bounded in reads and bytes: a port that keeps delivering cannot hold the tick
            try:
                n = self._ser.in_waiting
                if n <= 0:
                    limited = False
                    break
                data = self._ser.read(min(n, left))
            except self._serial_exc:
                self.counts.read_errors += 1
                limited = False
                break
            if not data:
                limited = False
                break
            self.counts.datagrams += 1
            left -= len(data)
            out.extend(self._ingest(data, now, datagram=False))
            if left <= 0:
                break
        self._poll_done(limited)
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
        The receivers' thresholds (``stale_s``, ``frozen_n``, ``max_angle_rad``, ``max_heave_m``,
        ``max_rate_rad_s``, ``max_heave_rate_m_s``, ``nominal_period_s``); for UDP ``source`` and
        ``max_per_poll``; for serial ``max_bytes_per_poll`` and ``baudrate`` (which a ``baud`` query
        must then agree with).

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

