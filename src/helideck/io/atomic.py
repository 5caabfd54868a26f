"""Atomic file writes: a file appears at its final path complete, or not at all."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


def write_bytes(path: str | Path, data: bytes, *, make_parents: bool = False) -> Path:
    """Write ``data`` to ``path`` atomically (temp file in the same folder, fsync, rename).

    The parent folder must exist unless ``make_parents``. The file gets the usual
    ``0666 & ~umask`` mode (``mkstemp`` alone would leave it 0600).
    """
    p = Path(path)
    if make_parents:
        p.parent.mkdir(parents=True, exist_ok=True)
    if p.is_dir():
        raise IsADirectoryError(21, "is a directory", str(p))
    if not p.parent.is_dir():
        raise FileNotFoundError(2, "the folder does not exist", str(p))
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".part", dir=p.parent)
    try:
        os.chmod(tmp, 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, p)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return p


def write_text(path: str | Path, text: str, *, make_parents: bool = False) -> Path:
    return write_bytes(path, text.encode("utf-8"), make_parents=make_parents)
