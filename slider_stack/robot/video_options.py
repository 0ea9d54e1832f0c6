"""The video flags of the commands that render (`--camera`, `--size`, `--overlay`): no MuJoCo import, so that
building the CLI stays light; ``robot.render`` does the rendering."""

from __future__ import annotations

import argparse
from typing import Any

WIDTH, HEIGHT = 1280, 720
VIEWS = ("track", "fixed", "top")


def add_video_arguments(p: Any) -> None:
    """--camera, --size and --overlay of a command with --video."""
    g = p.add_argument_group("video (with --video)")
    g.add_argument("--camera", choices=VIEWS, default="track",
                   help="track: follows the torso from the side-front, the robot half the frame height "
                        "(default); fixed: a wider view of the start; top: from above, following")
    g.add_argument("--size", type=parse_size, default=(WIDTH, HEIGHT), metavar="WxH",
                   help=f"frame size in pixels (default {WIDTH}x{HEIGHT})")
    g.add_argument("--overlay", action="store_true",
                   help="draw the commanded and measured speed and the foot contacts on the video")


def parse_size(text: str) -> tuple[int, int]:
    """'1280x720' -> (1280, 720) (an argparse type: the error names the format)."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT such as 1280x720, got {text!r}") from None
    if w < 16 or h < 16 or w > 7680 or h > 4320:
        raise argparse.ArgumentTypeError(f"{w}x{h} is outside 16x16 .. 7680x4320")
    return w, h
