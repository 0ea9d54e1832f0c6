"""Progress of long commands: a tqdm bar on stderr, never on stdout (so `--json` stays one clean line).

Library code wraps its long loops in ``bar(total, desc)`` and calls ``update()``; the CLI switches every bar off
at once with ``set_quiet(True)`` (the `--quiet` flag, added by ``add_quiet_argument``). Importing this module
imports no simulator: robot-side code may use it.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from collections.abc import Iterable, Iterator
from typing import IO, Any, TypeVar

T = TypeVar("T")

QUIET_ENV = "SLIDER_QUIET"  # set for a child process of a quiet command
_quiet = os.environ.get(QUIET_ENV) == "1"


def set_quiet(quiet: bool) -> None:
    """Switch every later bar (and ``note``) off or on for this process."""
    global _quiet
    _quiet = bool(quiet)


def quiet() -> bool:
    """Whether progress is switched off."""
    return _quiet


def add_quiet_argument(p: argparse.ArgumentParser) -> None:
    """--quiet: no progress on stderr (a command's results on stdout are unchanged)."""
    p.add_argument("--quiet", action="store_true", help="no progress bar on stderr")


class _Silent:
    """A bar that shows nothing (quiet): the same calls as tqdm's."""

    n = 0

    def set_postfix(self, *a: object, **k: object) -> None:
        pass

    def update(self, n: float = 1) -> None:
        self.n += n

    def set_postfix_str(self, s: str = "", refresh: bool = True) -> None:
        pass

    def set_description_str(self, s: str = "", refresh: bool = True) -> None:
        pass

    def close(self) -> None:
        pass

    def __enter__(self) -> _Silent:
        return self

    def __exit__(self, *exc: object) -> None:
        pass


def bar(total: float | None, desc: str, unit: str = "it", stream: IO[str] | None = None, **kw: Any) -> Any:
    """A progress bar of ``total`` units on stderr (a context manager: ``with bar(n, "slope") as b: b.update()``).

    Off a terminal the bar redraws at most every 2 s, so a log file gets a few lines, not thousands."""
    if _quiet:
        return _Silent()
    from tqdm import tqdm

    out = stream or sys.stderr
    tty = bool(getattr(out, "isatty", lambda: False)())
    return tqdm(total=total, desc=desc, unit=unit, file=out, leave=True, dynamic_ncols=tty,
                mininterval=0.1 if tty else 2.0, **kw)


def track(items: Iterable[T], desc: str, total: int | None = None, unit: str = "it") -> Iterator[T]:
    """Iterate ``items`` with a bar."""
    if total is None and hasattr(items, "__len__"):
        total = len(items)  # type: ignore[arg-type]
    with bar(total, desc, unit) as b:
        for x in items:
            yield x
            b.update(1)


def note(msg: str) -> None:
    """One line of progress text on stderr (not drawn over a bar); nothing when quiet."""
    if _quiet:
        return
    from tqdm import tqdm

    tqdm.write(msg, file=sys.stderr)


def say(msg: str) -> None:
    """One line of a command's output on stdout, printed above any bar (for lines that are results, not progress)."""
    from tqdm import tqdm

    tqdm.write(msg, file=sys.stdout)
    sys.stdout.flush()


def run_child(cmd: list[str], env: dict[str, str] | None = None) -> tuple[int, str]:
    """Run ``cmd`` with its stderr (its own bars) passed on to ours unless quiet; (exit code, its last stderr
    line) so a caller can name what went wrong."""
    env = {**(os.environ if env is None else env), QUIET_ENV: "1" if _quiet else "0"}
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    tail = b""
    assert proc.stderr is not None
    for chunk in iter(lambda: proc.stderr.read1(4096), b""):  # type: ignore[union-attr]
        tail = (tail + chunk)[-4096:]
        if not _quiet:
            sys.stderr.write(chunk.decode(errors="replace"))
            sys.stderr.flush()
    code = proc.wait()
    lines = [ln for ln in tail.decode(errors="replace").replace("\r", "\n").splitlines() if ln.strip()]
    return code, lines[-1] if lines else ""
