"""The DDS sockets of this process: keep Cyclone's receive sockets on loopback, and list what is bound where.

Cyclone DDS 11 binds its unicast receive sockets to INADDR_ANY whatever interface it is told to use, so a graph
configured for loopback would still accept packets sent to the machine's other addresses (a host on the robot's
network could announce itself and write `cmd_vel`). `pin_to_loopback()` fixes that inside the process: it points
the `bind` entry of libddsc's own import table (its GOT slot) at a wrapper that turns a bind to 0.0.0.0 into a
bind to 127.0.0.1 and leaves every other bind alone. Only libddsc's calls pass through it (not Python's, not other
libraries') and only while `loopback_binds()` is active: wrap the creation of a loopback domain in it (Cyclone
binds when a domain is created). `udp_sockets()` (read from /proc, as `ss` would) lets the caller check it.

Cyclone's configuration cannot do this instead: 11.0.1 rejects `<Internal><BindUnicastToInterfaceAddr>` as an
unknown element (it lived only between releases 0.5.0 and 0.5.1, 2020) and its ddsi_udp.c binds every unicast and
multicast receive socket to INADDR_ANY whatever the configuration, so with `NetworkInterface address="127.0.0.1"`,
`DontRoute`, `ParticipantIndex` auto or none, multicast on or off, the discovery and data receive sockets still
bind 0.0.0.0 (only the transmit socket binds 127.0.0.1), and the wheel's libddsc has no TCP transport.
"""

from __future__ import annotations

import ctypes
import os
import struct
from dataclasses import dataclass
from pathlib import Path

_AF_INET = 2
_LOOPBACK = bytes([127, 0, 0, 1])
_JUMP_SLOTS = {62: (7, 6), 183: (1026, 1025)}  # e_machine -> (JUMP_SLOT, GLOB_DAT): x86_64, aarch64
_BIND = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_int, ctypes.c_void_p, ctypes.c_uint32, use_errno=True)
_state: dict[str, object] = {}


class PinError(RuntimeError):
    """libddsc's bind could not be redirected (unknown ELF layout, no libddsc loaded)."""


@dataclass(frozen=True)
class UdpSocket:
    """One UDP socket of a process: local address and port (from /proc/net/udp)."""

    address: str
    port: int
    inode: int


# ---------------------------------------------------------------- audit
def _proc_udp(pid: int | str) -> dict[int, UdpSocket]:
    """inode -> socket, for the IPv4 UDP sockets of the network namespace of `pid`."""
    out = {}
    for line in Path(f"/proc/{pid}/net/udp").read_text().splitlines()[1:]:
        f = line.split()
        ip_hex, port_hex = f[1].split(":")
        ip = ".".join(str(b) for b in struct.pack("<I", int(ip_hex, 16)))
        out[int(f[9])] = UdpSocket(ip, int(port_hex, 16), int(f[9]))
    return out


def udp_sockets(pid: int | str = "self") -> list[UdpSocket]:
    """The IPv4 UDP sockets that process `pid` holds open, sorted by port."""
    table = _proc_udp(pid)
    fd_dir = Path(f"/proc/{pid}/fd")
    found = []
    for fd in fd_dir.iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue  # closed while we looked
        if target.startswith("socket:["):
            inode = int(target[8:-1])
            if inode in table:
                found.append(table[inode])
    return sorted(found, key=lambda s: s.port)


# ---------------------------------------------------------------- pinning
def _libddsc_mappings() -> dict[str, int]:
    """path -> load base of every libddsc mapped into this process."""
    bases: dict[str, int] = {}
    for line in Path("/proc/self/maps").read_text().splitlines():
        parts = line.split()
        if len(parts) >= 6 and os.path.basename(parts[5]).startswith("libddsc") and int(parts[2], 16) == 0:
            bases.setdefault(parts[5], int(parts[0].split("-")[0], 16))
    return bases


def _bind_slots(path: str) -> list[int]:
    """Offsets (from the load base) of the GOT slots through which `path` calls `bind`."""
    with open(path, "rb") as f:
        def read(offset: int, size: int) -> bytes:
            f.seek(offset)
            return f.read(size)

        head = read(0, 64)
        if head[:4] != b"\x7fELF" or head[4] != 2 or head[5] != 1:
            raise PinError(f"{path}: not a little-endian 64-bit ELF")
        machine = struct.unpack_from("<H", head, 18)[0]
        if machine not in _JUMP_SLOTS:
            raise PinError(f"{path}: machine {machine} not supported (x86_64 and aarch64 are)")
        shoff, = struct.unpack_from("<Q", head, 40)
        shentsize, shnum = struct.unpack_from("<HH", head, 58)
        sections = list(struct.iter_unpack("<IIQQQQIIQQ", read(shoff, shentsize * shnum)))
        dynsym_index = next((i for i, sec in enumerate(sections) if sec[1] == 11), None)  # SHT_DYNSYM
        if dynsym_index is None:
            raise PinError(f"{path}: no dynamic symbol table")
        dynsym = sections[dynsym_index]
        strtab = sections[dynsym[6]]
        names = read(strtab[4], strtab[5])
        bind_syms = {i for i, (st_name, *_) in enumerate(struct.iter_unpack("<IBBHQQ", read(dynsym[4], dynsym[5])))
                     if names[st_name:st_name + 5] == b"bind\0"}
        kinds = _JUMP_SLOTS[machine]
        slots = [r_offset for sec in sections if sec[1] == 4 and sec[6] == dynsym_index  # SHT_RELA on .dynsym
                 for r_offset, r_info, _ in struct.iter_unpack("<QQq", read(sec[4], sec[5]))
                 if r_info & 0xFFFFFFFF in kinds and r_info >> 32 in bind_syms]
    if not slots:
        raise PinError(f"{path}: no relocation for bind")
    return slots


def _make_wrapper(real_bind: ctypes._CFuncPtr) -> ctypes._CFuncPtr:
    def bind(fd: int, addr: int, addrlen: int) -> int:
        raw = ctypes.string_at(addr, addrlen)
        wildcard_v4 = addrlen >= 8 and struct.unpack_from("=H", raw)[0] == _AF_INET and raw[4:8] == b"\0\0\0\0"
        if _state.get("active") and wildcard_v4:
            fixed = ctypes.create_string_buffer(raw[:4] + _LOOPBACK + raw[8:], addrlen)
            ret = real_bind(fd, ctypes.addressof(fixed), addrlen)
        else:
            ret = real_bind(fd, addr, addrlen)
        # the callback's use_errno hands bind's errno back to Cyclone (EADDRINUSE drives its port search)
        ctypes.set_errno(ctypes.get_errno())
        return ret

    return _BIND(bind)


def pin_to_loopback() -> int:
    """Redirect libddsc's binds to 0.0.0.0 onto 127.0.0.1 (idempotent); the number of GOT slots patched.

    The redirection applies only while `loopback_binds()` is active.
    """
    if "wrapper" in _state:
        return int(_state["slots"])  # type: ignore[arg-type]
    import cyclonedds.domain  # noqa: F401  # loads libddsc

    bases = _libddsc_mappings()
    if not bases:
        raise PinError("libddsc is not loaded in this process")
    libc = ctypes.CDLL("libc.so.6", use_errno=True)
    real = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_int, ctypes.c_void_p, ctypes.c_uint32,
                            use_errno=True)(("bind", libc))
    wrapper = _make_wrapper(real)
    target = ctypes.cast(wrapper, ctypes.c_void_p).value
    libc.mprotect.argtypes = (ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int)
    page = os.sysconf("SC_PAGE_SIZE")
    n = 0
    for path, base in bases.items():
        for off in _bind_slots(path):
            addr = base + off
            # full RELRO maps the GOT read-only after loading: make its page writable again (read + write)
            if libc.mprotect(addr & ~(page - 1), page, 3) != 0:
                raise PinError(f"mprotect of libddsc's GOT failed (errno {ctypes.get_errno()})")
            ctypes.c_void_p.from_address(addr).value = target
            n += 1
    _state.update(wrapper=wrapper, real=real, slots=n)  # the callback must outlive every bind
    return n


def pinned() -> bool:
    """Whether `pin_to_loopback` has run in this process."""
    return "wrapper" in _state


class loopback_binds:  # noqa: N801  # a context manager, named for what it does
    """While active, libddsc's binds to 0.0.0.0 go to 127.0.0.1 (wrap the creation of a loopback domain)."""

    def __enter__(self) -> loopback_binds:
        pin_to_loopback()
        _state["active"] = True
        return self

    def __exit__(self, *exc: object) -> None:
        _state["active"] = False
