"""Shared memory between the loop's process and its DDS bridge: rings of float64 rows and seqlocked blocks.

The loop's process holds no DDS endpoint and so never waits for a DDS thread's GIL: it writes each tick's
snapshot into a ``ShmRing`` (single producer; a full ring drops the row and counts it) and reads the operator,
cmd_vel and external goal from a ``ShmBlock`` the bridge writes (a seqlock: odd sequence while writing, a read
that saw it change is retried on the next tick). Files are memory-mapped (``/dev/shm`` on the robot); the
creator (the loop) makes them, the other side attaches once they exist. Ordering relies on the CPU keeping
stores in order (x86 and the in-order stores numpy issues here); an ARM host would want a barrier.
"""

from __future__ import annotations

import mmap
import os
from pathlib import Path

import numpy as np

MAGIC = 0x534C4452  # "SLDR"
_HDR = 8  # uint64 words of header: magic, rows, width, head, tail, dropped, generation, spare


def _map(path: Path, size: int, create: bool) -> mmap.mmap:
    if create:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".new")
        fd = os.open(tmp, os.O_RDWR | os.O_CREAT | os.O_TRUNC, 0o644)
        try:
            os.ftruncate(fd, size)
            mm = mmap.mmap(fd, size)
        finally:
            os.close(fd)
        os.replace(tmp, path)  # atomic: the other side never attaches to a half-made file
        return mm
    fd = os.open(path, os.O_RDWR)
    try:
        return mmap.mmap(fd, size)
    finally:
        os.close(fd)



def _replaced(path: Path, ino: int) -> bool:
    """Whether the file at ``path`` is no longer the one (inode ``ino``) we mapped: its writer made a new one."""
    try:
        return os.stat(path).st_ino != ino
    except OSError:
        return False

class ShmRing:
    """A single-producer, single-consumer ring of ``rows`` x ``width`` float64 in a memory-mapped file.

    Same interface as ``loop.Handoff`` (``claim``/``commit`` on the producer's side, ``take`` on the consumer's),
    across processes. ``ShmRing.create(path, rows, width)`` on the producer's side, ``ShmRing.attach(path)``.
    """

    def __init__(self, path: str | os.PathLike[str], mm: mmap.mmap) -> None:
        self.path = Path(path)
        self._mm = mm
        self.hdr = np.ndarray((_HDR,), np.uint64, buffer=mm)
        if int(self.hdr[0]) != MAGIC:
            raise ValueError(f"{path}: not a slider shared-memory ring")
        self.rows, self.width = int(self.hdr[1]), int(self.hdr[2])
        self.buf = np.ndarray((self.rows, self.width), np.float64, buffer=mm, offset=_HDR * 8)
        self.ino = os.stat(self.path).st_ino

    @classmethod
    def create(cls, path: str | os.PathLike[str], rows: int, width: int) -> ShmRing:
        if rows < 2 or width < 1:
            raise ValueError("ShmRing: rows >= 2 and width >= 1")
        mm = _map(Path(path), _HDR * 8 + rows * width * 8, True)
        hdr = np.ndarray((_HDR,), np.uint64, buffer=mm)
        hdr[1], hdr[2] = rows, width
        hdr[0] = MAGIC  # last: an attaching reader sees a complete header or no magic
        return cls(path, mm)

    @classmethod
    def attach(cls, path: str | os.PathLike[str]) -> ShmRing:
        """Open an existing ring (FileNotFoundError until its producer made it)."""
        p = Path(path)
        with open(p, "rb") as f:
            head = np.frombuffer(f.read(_HDR * 8), np.uint64)
        if len(head) < _HDR or int(head[0]) != MAGIC:
            raise FileNotFoundError(f"{p}: not (yet) a complete ring")
        return cls(p, _map(p, _HDR * 8 + int(head[1]) * int(head[2]) * 8, False))

    @property
    def dropped(self) -> int:
        return int(self.hdr[5])

    @property
    def pushed(self) -> int:
        return int(self.hdr[3])

    def claim(self) -> np.ndarray | None:
        """The next free row (None, counted, when the consumer is a whole ring behind)."""
        head, tail = int(self.hdr[3]), int(self.hdr[4])
        if head - tail >= self.rows:
            self.hdr[5] += 1
            return None
        return self.buf[head % self.rows]

    def commit(self) -> None:
        """Publish the claimed row (the head moves after the row's stores)."""
        self.hdr[3] += 1

    def take(self, out: np.ndarray) -> bool:
        """Copy the oldest row into ``out`` (False when empty)."""
        head, tail = int(self.hdr[3]), int(self.hdr[4])
        if tail >= head:
            return False
        out[:] = self.buf[tail % self.rows]
        self.hdr[4] = tail + 1
        return True

    def replaced(self) -> bool:
        """Whether the producer made a new ring at this path since we attached (it restarted)."""
        return _replaced(self.path, self.ino)

    def close(self) -> None:
        self.buf = None  # type: ignore[assignment]
        self.hdr = None  # type: ignore[assignment]
        self._mm.close()


class ShmBlock:
    """One seqlocked row of float64 (``width`` values) in a memory-mapped file: one writer, any readers."""

    def __init__(self, path: str | os.PathLike[str], width: int, create: bool) -> None:
        self.path = Path(path)
        self.width = width
        if not create:
            if not self.path.exists() or self.path.stat().st_size < (2 + width) * 8:
                raise FileNotFoundError(f"{self.path}: not (yet) a complete block")
        self._mm = _map(self.path, (2 + width) * 8, create)
        self.seq = np.ndarray((2,), np.uint64, buffer=self._mm)  # sequence, spare
        self.values = np.ndarray((width,), np.float64, buffer=self._mm, offset=16)
        self.ino = os.stat(self.path).st_ino
        self._last = -1

    def write(self, values: np.ndarray) -> None:
        """Replace the values (seqlock: odd while writing)."""
        self.seq[0] += 1
        self.values[:] = values
        self.seq[0] += 1

    def read_new(self, out: np.ndarray) -> bool:
        """Copy the values into ``out`` if they changed since the last successful read and no write was under
        way (False otherwise: keep the previous ones)."""
        s1 = int(self.seq[0])
        if s1 == self._last or s1 & 1:
            return False
        out[:] = self.values
        if int(self.seq[0]) != s1:
            return False
        self._last = s1
        return True

    def replaced(self) -> bool:
        """Whether the writer made a new block at this path since we attached (it restarted)."""
        return _replaced(self.path, self.ino)

    def close(self) -> None:
        self.values = None  # type: ignore[assignment]
        self.seq = None  # type: ignore[assignment]
        self._mm.close()
