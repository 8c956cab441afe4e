"""Live output of a trial: one line per phase as it happens, with its time; ground names its object.

On a terminal a phase's start line is overwritten by its end line; elsewhere (a pipe, a log) both are
printed, so a script or a test can wait for "execute ..." before it acts.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import TextIO

from ogrg_robot.loop import PhaseEvent

WIDTH = 9  # the longest phase name ("perceive") and a space


def ground_detail(event: PhaseEvent, names: dict[int, str]) -> str:
    """'mustard_bottle (instance 2), confidence 0.93'; without ground truth the mask's size stands in."""
    parts = []
    if event.target is not None:
        parts.append(f"{names.get(event.target, 'object')} (instance {event.target})")
    elif event.mask_pixels is not None:
        parts.append(f"mask of {event.mask_pixels} px" if event.mask_pixels else "no object found")
    if event.confidence is not None:
        parts.append(f"confidence {event.confidence:.2f}")
    return ", ".join(parts)


def phase_line(event: PhaseEvent, names: dict[int, str]) -> str:
    if event.elapsed_s is None:
        return f"  {event.phase} ..."
    line = f"  {event.phase.ljust(WIDTH)}{event.elapsed_s:6.2f} s"
    detail = ground_detail(event, names) if event.phase == "ground" else ""
    return f"{line}  {detail}" if detail else line


def phase_printer(names: dict[int, str], stream: TextIO | None = None) -> Callable[[PhaseEvent], None]:
    """A ``Services.on_phase`` that prints each phase; a closed terminal (SIGHUP) stops the printing, not the
    trial: its abort must still be written."""
    out = stream or sys.stdout
    overwrite = out.isatty()
    broken = False

    def show(event: PhaseEvent) -> None:
        nonlocal broken
        if broken:
            return
        line = phase_line(event, names)
        try:
            if overwrite and event.elapsed_s is None:
                out.write(line)
            else:
                out.write(("\r\033[K" if overwrite else "") + line + "\n")
            out.flush()
        except OSError:
            broken = True

    return show
