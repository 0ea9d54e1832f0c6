"""Test peer: a fake Pico on a real pseudo-terminal that emits good lines mixed with every kind of bad input.

usage: python pico_writer.py LINK N_FIRST N_SECOND
Prints ``ready`` when its pty is up behind LINK, waits for ``go`` on stdin, writes a session, on ``cut`` writes
half a line, on ``unplug`` closes the pty, replugs behind the same LINK, prints ``ready``, waits for ``go``,
writes the second session, prints ``done`` and waits for stdin to close. Good sample i carries ax = i. Each
injected bad line is rejected once.
"""

import os
import sys
import time
import tty
from pathlib import Path

GOOD_FMT = "0.999,0.010,-0.035,0.000,0.012,-0.004,0.001,{i}.000,0.196,9.787\n"
BAD = [
    b"\x00\xff\x13\x11zz\x7f\n",  # garbage bytes (incl. XON/XOFF, which must not be eaten by flow control)
    b"0.999,0.010,-0.035,0.000,0.012,-0.004,0.001,0.687\n",  # too few fields
    b"0.999,0.010,-0.035,0.000,0.012,-0.004,0.001,0.687,0.196,9.787,3.0\n",  # too many
    b"0.999,0.010,-0.035,0.000,0.012,-0.0x4,0.001,0.687,0.196,9.787\n",  # not a number
    b"0.999,0.010,-0.035,0.000,nan,-0.004,0.001,0.687,0.196,9.787\n",  # NaN
    b"0.999,0.010,-0.035,0.000,0.012,-0.004,-inf,0.687,0.196,9.787\n",  # inf
    b"0.300,0.010,-0.035,0.000,0.012,-0.004,0.001,0.687,0.196,9.787\n",  # far from unit
    b"5" * 400 + b"\n",  # a lost newline: one over-long line
]
EXPECTED_BAD = {"garbage": 2, "field_count": 2, "not_number": 1, "non_finite": 2, "not_unit": 1}


def plug(link: Path) -> tuple[int, int]:
    master, slave = os.openpty()
    tty.setraw(slave)
    tmp = link.with_name(link.name + ".tmp")
    tmp.unlink(missing_ok=True)
    tmp.symlink_to(os.ttyname(slave))
    tmp.replace(link)
    return master, slave


def write(fd: int, data: bytes) -> None:
    while data:
        data = data[os.write(fd, data):]


def session(fd: int, first: int, n: int) -> None:
    write(fd, b"004,0.001,0.687,0.196,9.787\n")  # joined mid-line: the tail of a line whose start was missed
    for k, i in enumerate(range(first, first + n)):
        line = GOOD_FMT.format(i=i).encode()
        if k % 50 == 7:
            write(fd, line[:23])  # one line split across two writes (and two reads)
            time.sleep(0.002)
            write(fd, line[23:])
        else:
            write(fd, line)
        if k % (n // len(BAD) + 1) == 3:
            write(fd, BAD[(k // (n // len(BAD) + 1)) % len(BAD)])
        if k % 100 == 0:
            time.sleep(0.001)


def main() -> None:
    link, n1, n2 = Path(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
    master, slave = plug(link)
    print("ready", flush=True)
    assert sys.stdin.readline().strip() == "go"
    session(master, 0, n1)
    assert sys.stdin.readline().strip() == "cut"
    write(master, GOOD_FMT.format(i=999999).encode()[:30])  # cut off by the unplug: partial
    assert sys.stdin.readline().strip() == "unplug"  # once the reader holds the tail
    os.close(master)
    os.close(slave)
    time.sleep(0.2)
    master, slave = plug(link)
    print("ready", flush=True)
    assert sys.stdin.readline().strip() == "go"
    session(master, n1, n2)
    print("done", flush=True)
    sys.stdin.read()
    os.close(master)
    os.close(slave)


if __name__ == "__main__":
    main()
