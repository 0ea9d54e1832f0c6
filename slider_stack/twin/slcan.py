"""The USB-CAN adapter's end of an slcan (Lawicel ASCII) link, on a pseudo-terminal: the twin's CAN bus.

The host opens the pty's slave exactly as it would a real adapter (``can.Bus(interface="slcan",
channel=<path>)``); the twin owns the master and answers as the adapter firmware does:

    O / L / C          open / open listen-only / close the channel      -> CR (BELL when already in that state)
    S0..S8, sXXYY      bitrate (only while closed)                      -> CR (BELL while open)
    tIIILDD..          standard frame, TIIIIIIIILDD.. extended           -> CR (BELL while closed); ``frame_ack``
                                                                           b"z" gives Lawicel's z CR / Z CR
    rIIIL, RIIIIIIIIL  remote frames                                    -> as t / T
    V, v, N, F, Z      version, serial, status flags, timestamps        -> e.g. V1013 CR
    anything else      unknown command                                  -> BELL

Received frames go to a callback, which returns the frames the bus carries back (the motors' replies); those
are written to the host as ``tIIILDD..\\r`` lines. ``parse_command`` and ``encode_frame`` are the pure codec.
"""

from __future__ import annotations

import os
import select
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import can

from slider_stack.hardware.pty import PtyDevice
from slider_stack.service import ServiceThread

OK = b"\r"
ERROR = b"\a"
BITRATES = {"S0": 10_000, "S1": 20_000, "S2": 50_000, "S3": 100_000, "S4": 125_000, "S5": 250_000,
            "S6": 500_000, "S7": 750_000, "S8": 1_000_000}
MAX_LINE = 64  # the longest valid command is an extended frame: 1 + 8 + 1 + 16 = 26 characters


@dataclass(frozen=True)
class SlcanCommand:
    """One parsed host command: kind (open, listen, close, bitrate, frame, info, bad), a frame if any, detail."""

    kind: str
    frame: can.Message | None = None
    detail: str = ""


def parse_command(line: bytes) -> SlcanCommand:
    """One host command (without its CR) -> SlcanCommand; never raises (bad input is kind ``bad``)."""
    try:
        s = line.decode("ascii")
    except UnicodeDecodeError:
        return SlcanCommand("bad", detail="non-ASCII bytes")
    if not s:
        return SlcanCommand("info", detail="")  # an empty line: adapters answer CR (python-can sends one)
    c = s[0]
    if s in ("O", "L", "C"):
        return SlcanCommand({"O": "open", "L": "listen", "C": "close"}[s])
    if s in BITRATES or (c == "s" and len(s) == 5 and _is_hex(s[1:])):
        return SlcanCommand("bitrate", detail=s)
    if s in ("V", "v", "N", "F") or (c == "Z" and s[1:] in ("0", "1")):
        return SlcanCommand("info", detail=s)
    if c in "tTrR":
        id_len = 3 if c in "tr" else 8
        head = s[1 : 1 + id_len]
        dlc_s = s[1 + id_len : 2 + id_len]
        if len(head) != id_len or not _is_hex(head) or not dlc_s.isdigit() or int(dlc_s) > 8:
            return SlcanCommand("bad", detail=f"malformed frame {s!r}")
        can_id, dlc = int(head, 16), int(dlc_s)
        if (c in "tr" and can_id > 0x7FF) or can_id > 0x1FFFFFFF:
            return SlcanCommand("bad", detail=f"id out of range in {s!r}")
        body = s[2 + id_len :]
        if c in "rR":
            if body:
                return SlcanCommand("bad", detail=f"remote frame with data {s!r}")
            return SlcanCommand("frame", can.Message(arbitration_id=can_id, is_extended_id=c == "R",
                                                     is_remote_frame=True, dlc=dlc))
        if len(body) != 2 * dlc or (body and not _is_hex(body)):
            return SlcanCommand("bad", detail=f"data does not match dlc {dlc} in {s!r}")
        return SlcanCommand("frame", can.Message(arbitration_id=can_id, is_extended_id=c == "T",
                                                 data=bytes.fromhex(body)))
    return SlcanCommand("bad", detail=f"unknown command {s[:16]!r}")


def _is_hex(s: str) -> bool:
    return bool(s) and all(ch in "0123456789abcdefABCDEF" for ch in s)


def encode_frame(msg: can.Message) -> bytes:
    """The adapter's line for one received frame, e.g. ``b't0008010203040506\\r'``."""
    if msg.is_remote_frame:
        head = f"R{msg.arbitration_id:08X}" if msg.is_extended_id else f"r{msg.arbitration_id:03X}"
        return f"{head}{msg.dlc:d}\r".encode()
    head = f"T{msg.arbitration_id:08X}" if msg.is_extended_id else f"t{msg.arbitration_id:03X}"
    return f"{head}{len(msg.data):d}{bytes(msg.data).hex().upper()}\r".encode()


@dataclass
class SlcanStats:
    """Counters of one adapter: frames from and to the host, bad commands, replies dropped (host not reading)."""

    rx_frames: int = 0
    tx_frames: int = 0
    bad_commands: int = 0
    refused: int = 0  # frames sent while the channel was closed, bitrate changes while open
    dropped: int = 0
    overlong: int = 0
    last_bad: str = ""


Handler = Callable[[can.Message], Sequence[can.Message]]


class SlcanAdapter:
    """The adapter state machine (no I/O): feed it host bytes, get back the bytes the adapter answers."""

    VERSION = b"V1013\r"
    SERIAL = b"NTWIN\r"

    def __init__(self, handler: Handler, frame_ack: bytes = b"") -> None:
        self.handler = handler
        # b"": a bare CR per sent frame (python-can needs nothing more, and parsing "z" costs its reader ~25 %
        # more CPU per frame); b"z": Lawicel's z CR / Z CR
        self.frame_ack = frame_ack
        self.is_open = False
        self.listen_only = False
        self.bitrate: int | None = None
        self.stats = SlcanStats()
        self._buf = bytearray()

    def feed(self, data: bytes) -> bytes:
        """Host bytes in (any chunking), the adapter's answer bytes out (acks, info and reply frames)."""
        out = bytearray()
        self._buf += data
        while True:
            i = self._buf.find(b"\r")
            if i < 0:
                if len(self._buf) > MAX_LINE:  # a lost terminator: drop the garbage, answer BELL once
                    self.stats.overlong += 1
                    self._buf.clear()
                    out += ERROR
                break
            line = bytes(self._buf[:i]).lstrip(b"\n")
            del self._buf[: i + 1]
            out += self.command(line)
        return bytes(out)

    def command(self, line: bytes) -> bytes:
        """One command line (without CR) -> the adapter's answer bytes."""
        cmd = parse_command(line)
        if cmd.kind == "bad":
            self.stats.bad_commands += 1
            self.stats.last_bad = cmd.detail
            return ERROR
        if cmd.kind in ("open", "listen"):
            if self.is_open:
                return ERROR
            self.is_open, self.listen_only = True, cmd.kind == "listen"
            return OK
        if cmd.kind == "close":
            was = self.is_open
            self.is_open = False
            return OK if was else ERROR
        if cmd.kind == "bitrate":
            if self.is_open:
                self.stats.refused += 1
                return ERROR
            self.bitrate = BITRATES.get(cmd.detail)
            return OK
        if cmd.kind == "info":
            return {"V": self.VERSION, "v": b"v1013\r", "N": self.SERIAL, "F": b"F00\r"}.get(cmd.detail, OK)
        if cmd.frame is None or not self.is_open or self.listen_only:
            self.stats.refused += 1
            return ERROR
        self.stats.rx_frames += 1
        ack = (self.frame_ack.upper() if cmd.frame.is_extended_id else self.frame_ack) + OK
        replies = b"".join(encode_frame(m) for m in self.handler(cmd.frame))
        return ack + replies

    def deliver(self, msg: can.Message) -> bytes:
        """Bytes for a frame the bus carries to the host unprompted (empty while the channel is closed)."""
        return encode_frame(msg) if self.is_open else b""


class SlcanPty(PtyDevice):
    """A pty whose slave path a host opens as an slcan adapter; a thread serves the master side.

    ``link``: an optional stable symlink to the slave (like ``/dev/serial/by-id/...``). ``silent`` (settable at
    any time) makes the bus go quiet: frames are still acked by the adapter but nothing answers them.
    """

    PENDING_MAX = 16384  # bytes queued for a host that stopped reading; past this, answers are dropped
    WRITE_ERRORS = (BlockingIOError, OSError)  # OSError: no host has the slave open right now
    coalesce_s = 0.0001  # quiet time (s) that ends a burst of host commands (a burst is one write from our hosts)

    def __init__(self, handler: Handler, link: str | os.PathLike[str] | None = None, name: str = "slcan") -> None:
        super().__init__(link)
        self.name = name
        self.silent = False
        self._handler = handler
        self.adapter = SlcanAdapter(self._serve)
        self._stop = threading.Event()
        self._service = ServiceThread(self._loop, f"slcan-{name}", self._stop, join_timeout_s=1.0)
        self.errors = 0

    def _serve(self, msg: can.Message) -> Sequence[can.Message]:
        if self.silent:
            return ()
        replies = self._handler(msg)
        self.adapter.stats.tx_frames += len(replies)
        return replies

    def start(self) -> SlcanPty:
        """Start serving the master side (idempotent)."""
        self._service.start()
        return self

    def _loop(self) -> None:
        while not self._stop.is_set():
            data = self._read(0.05)
            if data is None:
                return  # closed
            if not data:
                self._flush()
                continue
            # Gather the host's whole burst (one command per motor, back to back) before answering: a pty
            # slave is briefly not writable while the kernel delivers our answer to it, and pyserial's write
            # timeout (10 ms in the motor manager) counts that wait; one answer per burst keeps it rare.
            while True:
                more = self._read(self.coalesce_s)
                if not more:
                    break
                data += more
            try:
                answer = self.adapter.feed(data)
            except Exception:  # noqa: BLE001 - a bug in a handler must not stop the bus silently
                self.errors += 1
                answer = ERROR
            self.write(answer)

    def _read(self, timeout: float) -> bytes | None:
        """Bytes from the host within ``timeout`` (b'' if none), None once the pty is closed."""
        try:
            ready, _, _ = select.select([self._master], [], [], timeout)
        except (OSError, ValueError):
            return None
        if not ready:
            return b""
        try:
            return os.read(self._master, 4096)
        except BlockingIOError:
            return b""
        except OSError:  # no host has the slave open right now (EIO): wait for the next one
            time.sleep(0.01)
            return b""

    def write(self, data: bytes) -> None:
        """Queue bytes for the host without ever blocking (whole writes dropped when it lags too far)."""
        if not self._queue(data):
            self.adapter.stats.dropped += 1

    def close(self) -> None:
        """Stop serving and unplug (the host's next read or write fails; the link goes)."""
        self._service.stop()
        self._unplug()

    def __enter__(self) -> SlcanPty:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()
