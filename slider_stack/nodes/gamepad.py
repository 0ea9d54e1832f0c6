"""Gamepad backends for the joystick node: evdev (Linux, no window needed) or pygame, whichever is installed.

`open_gamepad(device)` returns an object whose `poll()` gives (axes [lx, ly, rx] in [-1, 1], buttons 0/1,
newly pressed roles {"enable", "estop", "reset"}), never blocking. Button roles follow the common layout
(Xbox/PS): Start = enable toggle, B/East = e-stop, Select/Back = reset.
"""

from __future__ import annotations

import os
from typing import Any


class NoGamepad(RuntimeError):
    """No gamepad library or no gamepad connected."""


class EvdevPad:
    """A gamepad read through Linux evdev."""

    def __init__(self, device: str = "") -> None:
        import evdev

        self._ev = evdev
        paths = [device] if device else evdev.list_devices()
        for path in paths:
            dev = evdev.InputDevice(path)
            caps = dev.capabilities()
            if evdev.ecodes.EV_ABS in caps and evdev.ecodes.EV_KEY in caps:
                self.dev = dev
                break
        else:
            raise NoGamepad("no gamepad among the evdev devices (is it connected? is /dev/input readable?)")
        e = evdev.ecodes
        self._axes = {e.ABS_X: 0, e.ABS_Y: 1, e.ABS_RX: 2}
        self._ranges = {code: self.dev.absinfo(code) for code in self._axes}
        self._roles = {e.BTN_START: "enable", e.BTN_EAST: "estop", e.BTN_SELECT: "reset"}
        self.axes = [0.0, 0.0, 0.0]
        self.buttons = {code: 0 for code in self._roles}

    def poll(self) -> tuple[list[float], list[int], set[str]]:
        """Drain pending events; (axes, buttons, newly pressed roles)."""
        pressed: set[str] = set()
        e = self._ev.ecodes
        try:
            for ev in self.dev.read():
                if ev.type == e.EV_ABS and ev.code in self._axes:
                    info = self._ranges[ev.code]
                    mid, half = (info.max + info.min) / 2, (info.max - info.min) / 2 or 1
                    self.axes[self._axes[ev.code]] = max(-1.0, min(1.0, (ev.value - mid) / half))
                elif ev.type == e.EV_KEY and ev.code in self._roles:
                    if ev.value == 1 and not self.buttons[ev.code]:
                        pressed.add(self._roles[ev.code])
                    self.buttons[ev.code] = int(ev.value != 0)
        except BlockingIOError:
            pass
        return list(self.axes), list(self.buttons.values()), pressed


class PygamePad:
    """A gamepad read through pygame's joystick module (headless: no window is opened)."""

    ROLE_BUTTONS = {7: "enable", 1: "estop", 6: "reset"}  # SDL's Xbox layout: Start, B, Back

    def __init__(self) -> None:
        os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
        import pygame

        self._pg = pygame
        pygame.init()
        pygame.joystick.init()
        if pygame.joystick.get_count() == 0:
            raise NoGamepad("pygame sees no joystick")
        self.js = pygame.joystick.Joystick(0)
        self.prev = [0] * self.js.get_numbuttons()

    def poll(self) -> tuple[list[float], list[int], set[str]]:
        """Current axes and buttons; newly pressed roles."""
        self._pg.event.pump()
        axes = [self.js.get_axis(i) if i < self.js.get_numaxes() else 0.0 for i in (0, 1, 3)]
        buttons = [self.js.get_button(i) for i in range(self.js.get_numbuttons())]
        pressed = {role for i, role in self.ROLE_BUTTONS.items()
                   if i < len(buttons) and buttons[i] and not self.prev[i]}
        self.prev = buttons
        return axes, buttons, pressed


def open_gamepad(device: str = "") -> Any:
    """The first backend that finds a gamepad; NoGamepad naming the fix if none does."""
    errors = []
    for backend in (EvdevPad, PygamePad):
        try:
            return backend(device) if backend is EvdevPad else backend()
        except ModuleNotFoundError as e:
            errors.append(f"{backend.__name__}: {e.name} not installed")
        except (NoGamepad, OSError) as e:
            errors.append(f"{backend.__name__}: {e}")
    raise NoGamepad("no gamepad: " + "; ".join(errors) + ". Install `evdev` (Linux) or `pygame`, connect a pad, "
                    "or use source: keyboard / script")
