"""The one document at the top of a recording's layout: how the trial ended, then how it got there.

The recorder fills a ``TrialStory`` as the trial runs and logs ``markdown()`` after each change, so
a recording whose writer died still says how far the trial got.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class PhaseTime:
    started_s: float  # on the trial timeline
    took_s: float | None = None  # wall-clock seconds, as the loop measured them


@dataclass
class TrialStory:
    trial_id: str
    metadata: dict[str, Any]
    instruction: str | None = None
    instruction_kind: str | None = None
    grounded: str | None = None  # "mustard_bottle (instance 2)"
    confidence: float | None = None  # mean score over the mask
    mask_pixels: int | None = None
    grasp: dict[str, Any] | None = None
    phases: dict[str, PhaseTime] = field(default_factory=dict)
    verdict: dict[str, Any] | None = None
    events: list[str] = field(default_factory=list)  # warnings and errors, in order

    def headline(self) -> str:
        v = self.verdict
        if v is None:
            last = next(reversed(self.phases), None)
            return f"Running{f' ({last})' if last else ''}: the trial has not finished"
        status, reason = v.get("status"), v.get("failure_reason")
        if status == "aborted":
            return f"Aborted: {reason or 'no reason recorded'}"
        if status == "failed":
            return f"Failure: {reason or 'no reason recorded'}"
        if v.get("grounding_correct") is False:
            return "Failure: the wrong object was grounded"
        if v.get("grasp_success") is True:
            return "Success: the right object was grasped and lifted"
        if v.get("grasp_success") is False:
            return "Failure: the object was not lifted"
        if reason:
            return f"Done: {reason}"
        return "Done: the outcome was not checked (label it with `ogrg trials label`)"

    def markdown(self) -> str:
        m = self.metadata
        lines = [f"# {self.headline()}", ""]
        if self.instruction is not None:
            kind = f" ({self.instruction_kind})" if self.instruction_kind else ""
            lines.append(f"- **Instruction:** \"{self.instruction}\"{kind}")
        if self.grounded is not None or self.mask_pixels is not None:
            what = self.grounded or "a region with no name (only a simulated rig knows the objects)"
            conf = f", confidence {self.confidence:.2f}" if self.confidence is not None else ""
            lines.append(f"- **Grounded:** {what}{conf}, {self.mask_pixels or 0} pixels")
        if self.grasp is not None:
            lines.append(f"- **Grasp:** {_grasp_text(self.grasp)}")
        if self.verdict is not None:
            v = self.verdict
            lines.append(f"- **Right object:** {_yes_no(v.get('grounding_correct'))}; "
                         f"**lifted:** {_yes_no(v.get('grasp_success'))}")
        lines.append(f"- **Method:** {m.get('method', '?')} on rig {m.get('rig', '?')}")
        if self.phases:
            lines += ["", "| phase | starts at (trial time) | took (wall clock) |", "|---|---|---|"]
            for name, p in self.phases.items():
                took = "running" if p.took_s is None else f"{p.took_s:.2f} s"
                lines.append(f"| {name} | {p.started_s:.2f} s | {took} |")
            lines += ["", "Trial time is the rig's clock: a simulated world stands still while the models run."]
        if self.events:
            lines += ["", "**Warnings and errors:**"] + [f"- {e}" for e in self.events]
        lines += ["", "## Details", ""]
        details = {"trial_id": self.trial_id, **m}
        lines += [f"- {k}: `{details[k]}`" for k in sorted(details) if details[k] not in (None, "")]
        return "\n".join(lines) + "\n"


def _yes_no(value: bool | None) -> str:
    return "not checked" if value is None else ("yes" if value else "no")


def _grasp_text(g: dict[str, Any]) -> str:
    T = np.asarray(g["T_base_tool"], dtype=float)
    x, y, z = T[:3, 3]
    return (f"at ({x:.3f}, {y:.3f}, {z:.3f}) m in the base frame, angle {np.degrees(g['angle']):.0f} deg, "
            f"opening {100 * g['width']:.1f} cm, quality {g['quality']:.2f} (pixel {g['u']:.0f}, {g['v']:.0f})")
