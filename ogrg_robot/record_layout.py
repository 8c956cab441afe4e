"""The viewer layout stored in each recording: the outcome first, then only the views the trial logged.

Top row: the summary document, the camera image (tabs: scene with the mask and the grasp, depth,
each logged map with its range in the tab name) and the 3-D scene. Then the phases on the trial
timeline, and underneath the joint and gripper plots and the log. Each text view holds one
document; plots hide their legends (a hover names the curve) so no legend covers data.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

# Entity paths the layout names (record.py logs them; kept here so the layout needs nothing else).
SUMMARY = "trial/summary"
PHASE_STATE = "trial/phase"
STEP_STATE = "trial/step"
WORLD = "world"
IMAGE = "world/camera/image"
RGB = "world/camera/image/rgb"
DEPTH = "world/camera/image/depth"
TARGET_MASK = "world/camera/image/target_mask"
GRASP_2D = "world/camera/image/grasp"
PLANNED_JOINTS = "plan/q"
MEASURED_JOINTS = "measured/q"
GRIPPER_CLOSED = "gripper/closed"
MAPS = "maps"


@dataclass
class Logged:
    """What a trial has logged so far, which decides the views."""

    frame: bool = False
    maps: dict[str, str] = field(default_factory=dict)  # map name -> its range, in the order logged
    joints: bool = False
    gripper: bool = False


def layout(logged: Logged) -> Any:
    """The rerun blueprint for what ``logged`` says is in the recording."""
    import rerun.blueprint as rrb
    from rerun.blueprint.encodings import TextLogColumn, TextLogColumnKind

    top: list[Any] = [rrb.TextDocumentView(name="summary", origin=SUMMARY, contents="$origin")]
    shares = [1.0]
    images: list[Any] = []
    if logged.frame:
        images += [
            rrb.Spatial2DView(name="scene", origin=IMAGE, contents=[f"+ /{RGB}", f"+ /{TARGET_MASK}", f"+ /{GRASP_2D}"]),
            rrb.Spatial2DView(name="depth", origin=IMAGE, contents=[f"+ /{DEPTH}", f"+ /{TARGET_MASK}", f"+ /{GRASP_2D}"]),
        ]
    images += [rrb.Spatial2DView(name=f"{name} ({span})", origin=f"{MAPS}/{name}", contents="$origin")
               for name, span in logged.maps.items()]
    if images:
        top.append(rrb.Tabs(*images))
        shares.append(1.2)
    # Looking at the workspace from the front left, above the table: the arm, the camera and the objects in view.
    eye = rrb.EyeControls3D(position=(1.25, -0.75, 0.75), look_target=(0.45, 0.0, 0.15), eye_up=(0.0, 0.0, 1.0))
    top.append(rrb.Spatial3DView(name="3-D scene", origin=WORLD, contents=["+ $origin/**", f"- /{DEPTH}"],
                                 eye_controls=eye))
    shares.append(1.6)
    no_legend = rrb.PlotLegend(visible=False)
    bottom: list[Any] = []
    if logged.joints:
        bottom.append(rrb.TimeSeriesView(name="joints (rad): measured thick, planned thin", origin="/",
                                         contents=[f"+ /{PLANNED_JOINTS}/**", f"+ /{MEASURED_JOINTS}/**"],
                                         plot_legend=no_legend))
    if logged.gripper:
        bottom.append(rrb.TimeSeriesView(name="gripper closed (1) / open (0)", origin=GRIPPER_CLOSED,
                                         contents="$origin", plot_legend=no_legend))
    columns = rrb.TextLogColumns(
        text_log_columns=[TextLogColumn(TextLogColumnKind.Body), TextLogColumn(TextLogColumnKind.LogLevel),
                          TextLogColumn(TextLogColumnKind.EntityPath)],
    )
    levels = rrb.TextLogRows(filter_by_log_level=["CRITICAL", "ERROR", "WARN", "INFO", "DEBUG", "TRACE"])
    bottom.append(rrb.TextLogView(name="log", origin="/", contents=["+ /trial/**", "+ /gripper/**"],
                                  columns=columns, rows=levels))
    rows: list[Any] = [rrb.Horizontal(*top, column_shares=shares),
                       rrb.StateTimelineView(name="phases and steps", origin="/trial",
                                             contents=[f"+ /{PHASE_STATE}", f"+ /{STEP_STATE}"]),
                       rrb.Horizontal(*bottom)]
    # The side panels start folded so the views get the room; the time panel shows its scrubber only.
    return rrb.Blueprint(rrb.Vertical(*rows, row_shares=[3.0, 0.6, 1.4]), rrb.BlueprintPanel(state="collapsed"),
                         rrb.SelectionPanel(state="collapsed"), rrb.TimePanel(state="collapsed"))
