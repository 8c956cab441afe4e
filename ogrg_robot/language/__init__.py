"""Instructions in the paper's four kinds: generated from a scene, and parsed back to one object.

Kinds (the paper's grounding table):

- ``attr_cls``: colour, shape and category, e.g. "the yellow cuboid mustard bottle", "the red cup".
- ``attr_base``: colour and shape only, e.g. "the yellow cuboid", "the green sphere".
- ``abs``: a position in the workspace, e.g. "the bottom center dice", "the banana at the middle
  right of the workspace", "the leftmost apple".
- ``rel``: a position relative to a reference object, e.g. "the tissue box to the upper right of
  the green cup", "the mustard bottle below the sponge".

Spatial semantics, in the words' image sense (``ogrg_robot.sim.spec``: base +x, away from the
robot, is the image's TOP; base +y is the image's LEFT). Only object positions (x, y) count.

- Workspace cells: WORKSPACE_X x WORKSPACE_Y is cut into thirds along each axis: rows top /
  middle / bottom (x high to low), columns left / center / right (y high to low). The outer
  cells extend beyond the workspace, so every point lies in exactly one cell. "the top left X"
  names a cell, "the X at the top of the workspace" (or "in the top row") a row, "the X on the
  left" (or "in the left column") a column, "the X in the center" (or "in the middle") the
  middle-center cell.
- Extremes: "leftmost" (largest y), "rightmost" (smallest y), "topmost"/"uppermost" (largest x),
  "bottommost" (smallest x) among the objects that match the noun.
- Relations: the direction from the reference to the target, in image terms (up = +x,
  right = -y), falls in one of 8 sectors of 45 degrees centred on right, upper right, above,
  upper left, left, lower left, below, lower right. "nearest to" / "closest to" / "next to":
  the matching object nearest the reference.
- Uniqueness: the noun (category, colour, shape: whichever are said) selects candidates; an
  instruction names an object when exactly one candidate satisfies the spatial predicate. The
  reference must itself be named uniquely, by category or colour + category, and is never
  a candidate.

``resolve`` applies these predicates exactly (margin 0). ``describe`` uses the same predicates
with a safety margin (a generated instruction's target is clearly inside its cell/sector and
every other candidate clearly outside), and checks each text by parsing it back with
``resolve``, so each generated instruction names exactly its target. It names, and relates
to, only objects on the workspace (within NAMEABLE_MARGIN of it), which the camera covers: one
that rolled away after a drop is still a candidate that an instruction must rule out, but never
the target or the reference.
"""

from ogrg_robot.language.generate import describe, generate
from ogrg_robot.language.parse import parse
from ogrg_robot.language.query import (
                                       DEFAULT_WORKSPACE,
                                       EXAMPLE,
                                       KINDS,
                                       Cell,
                                       Extreme,
                                       Instruction,
                                       Noun,
                                       Query,
                                       Relation,
                                       Workspace2D,
)
from ogrg_robot.language.spatial import candidates, resolve, scores, where_scores

__all__ = [
    "DEFAULT_WORKSPACE", "EXAMPLE", "KINDS", "Cell", "Extreme", "Instruction", "Noun", "Query", "Relation", "Workspace2D",
    "candidates", "describe", "generate", "parse", "resolve", "scores", "where_scores",
]
