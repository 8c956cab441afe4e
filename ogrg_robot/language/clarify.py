"""When an instruction names several objects: which ones, said by where they are, and words for the one chosen."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ogrg_robot.language.generate import describe
from ogrg_robot.language.parse import parse
from ogrg_robot.language.query import DEFAULT_WORKSPACE, Cell, Workspace2D
from ogrg_robot.language.spatial import COLS, ROWS, cell_score, scores
from ogrg_robot.perception import SceneObject

COLUMN_WORDS = {"left": "left", "center": "middle", "right": "right"}
ROW_WORDS = {"top": "far", "middle": "middle", "bottom": "near"}  # top of the workspace = away from the robot


def matching(text: str, objects: Sequence[SceneObject], workspace: Workspace2D = DEFAULT_WORKSPACE) -> list[SceneObject]:
    """The objects that satisfy ``text`` (several where it is ambiguous); OgrgError where it cannot be read."""
    cands, values = scores(parse(text), objects, workspace)
    return [o for o, v in zip(cands, values) if v > 0]


def where_said(p: Sequence[float], workspace: Workspace2D = DEFAULT_WORKSPACE) -> str:
    """Where ``p`` is, as a person at the robot says it: "left, near", "middle, far"."""
    col = max(COLS, key=lambda c: cell_score(p, Cell(None, c), workspace))
    row = max(ROWS, key=lambda r: cell_score(p, Cell(r, None), workspace))
    return f"{COLUMN_WORDS[col]}, {ROW_WORDS[row]}"


def naming(objects: Sequence[SceneObject], target: int, workspace: Workspace2D = DEFAULT_WORKSPACE) -> str | None:
    """An instruction that names only ``target`` (by position first), as the generator writes one; None if none does."""
    rng = np.random.default_rng(target)  # the same words for the same choice
    for kind in ("abs", "rel", "attr_cls", "attr_base"):
        ins = describe(objects, target, kind, rng, workspace)
        if ins is not None:
            return ins.text
    return None
