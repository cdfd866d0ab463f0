"""Where the runtime's skill and velocity commands come from: a schedule file, the keyboard, or a
gamepad (evdev, imported only when asked for). Each source answers ``poll(t)`` once per cycle with
(skill index, c_v m/s), or None once it has nothing more to say (the runtime then stops)."""

from __future__ import annotations

import os
import select
import sys
from pathlib import Path

from dataset_tools.files import InputError
from smsl_train.env.config import QUADRUPED, SKILLS
from smsl_train.trainer.play import Segment, parse_schedule

VELOCITY_STEP = 0.1  # m/s per key press / per gamepad notch
VELOCITY_RANGE = (-0.5, 0.5)  # m/s, the training range (env.config.CommandConfig)


class ScheduleCommands:
    """Segments ``skill:c_v:seconds`` (play's syntax), from a string or a file (one per line or
    comma-separated, '#' comments); None after the last segment ends."""

    def __init__(self, segments: list[Segment]):
        self.segments = segments
        self.ends = []
        t = 0.0
        for s in segments:
            t += s.seconds
            self.ends.append(t)

    @classmethod
    def from_file(cls, path: str | Path) -> ScheduleCommands:
        path = Path(path)
        try:
            text = path.read_text()
        except OSError as exc:
            raise InputError(f"cannot read the schedule ({exc.strerror})", path) from None
        parts = [ln.split("#")[0].strip() for ln in text.replace(",", "\n").splitlines()]
        try:
            return cls(parse_schedule(",".join(p for p in parts if p)))
        except ValueError as exc:
            raise InputError(str(exc), path) from None

    @property
    def duration(self) -> float:
        return self.ends[-1]

    def poll(self, t: float) -> tuple[int, float] | None:
        for seg, end in zip(self.segments, self.ends, strict=True):
            if t < end - 1e-9:
                return seg.skill, seg.velocity
        return None


class KeyboardCommands:
    """Single keys on a terminal: b biped, q quadruped, w / s velocity +- 0.1 m/s, 0 velocity 0,
    x stop. Reads stdin without blocking (cbreak mode while a terminal is attached)."""

    HELP = "keys: b biped, q quadruped, w/s velocity +-0.1 m/s, 0 stop moving, x quit (then damping)"

    def __init__(self, stream=None):
        self.stream = stream or sys.stdin
        self.skill, self.velocity, self.quit = QUADRUPED, 0.0, False
        self._saved = None
        if self.stream.isatty():
            import termios
            import tty

            fd = self.stream.fileno()
            self._saved = termios.tcgetattr(fd)
            tty.setcbreak(fd)

    def close(self) -> None:
        if self._saved is not None:
            import termios

            termios.tcsetattr(self.stream.fileno(), termios.TCSADRAIN, self._saved)
            self._saved = None

    def key(self, ch: str) -> None:
        lo, hi = VELOCITY_RANGE
        if ch == "b":
            self.skill = SKILLS.index("biped")
        elif ch == "q":
            self.skill = SKILLS.index("quadruped")
        elif ch == "w":
            self.velocity = min(hi, round(self.velocity + VELOCITY_STEP, 3))
        elif ch == "s":
            self.velocity = max(lo, round(self.velocity - VELOCITY_STEP, 3))
        elif ch == "0":
            self.velocity = 0.0
        elif ch == "x":
            self.quit = True

    def poll(self, t: float) -> tuple[int, float] | None:
        fd = self.stream.fileno()
        while select.select([fd], [], [], 0)[0]:
            data = os.read(fd, 64).decode(errors="ignore")
            if not data:
                break
            for ch in data:
                self.key(ch)
        return None if self.quit else (self.skill, self.velocity)


class GamepadCommands:
    """A gamepad through evdev (Linux; ``pip install evdev``): left stick forward/back sets c_v
    over the training range, button A (BTN_SOUTH) the quadruped, B (BTN_EAST) the biped, START quits."""

    def __init__(self, dev, ecodes):
        """``dev``: an opened evdev InputDevice (or anything with its ``read_one()`` and
        ``absinfo(code)``); ``ecodes``: evdev's event codes. :meth:`open` opens a device file."""
        self.dev, self.ecodes = dev, ecodes
        absinfo = self.dev.absinfo(self.ecodes.ABS_Y)
        self.lo, self.hi = absinfo.min, absinfo.max
        self.skill, self.velocity, self.quit = QUADRUPED, 0.0, False

    @classmethod
    def open(cls, device: str) -> GamepadCommands:
        try:
            import evdev
        except ImportError:
            raise InputError("--gamepad needs the evdev package (pip install evdev)") from None
        try:
            dev = evdev.InputDevice(device)
        except OSError as exc:
            raise InputError(f"cannot open the gamepad ({exc.strerror})", device) from None
        return cls(dev, evdev.ecodes)

    def poll(self, t: float) -> tuple[int, float] | None:
        e = self.ecodes
        while True:
            event = self.dev.read_one()
            if event is None:
                break
            if event.type == e.EV_ABS and event.code == e.ABS_Y:
                u = (event.value - self.lo) / max(self.hi - self.lo, 1) * 2 - 1  # -1 up .. +1 down
                self.velocity = round(round(-u * VELOCITY_RANGE[1] / VELOCITY_STEP) * VELOCITY_STEP, 3)
            elif event.type == e.EV_KEY and event.value == 1:
                if event.code == e.BTN_SOUTH:
                    self.skill = SKILLS.index("quadruped")
                elif event.code == e.BTN_EAST:
                    self.skill = SKILLS.index("biped")
                elif event.code == e.BTN_START:
                    self.quit = True
        return None if self.quit else (self.skill, self.velocity)
