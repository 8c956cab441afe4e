"""The reference meaning of positions and relations (#19): independent of the grounders, agreeing with the generator."""

from __future__ import annotations

import ast
import math
from pathlib import Path

import numpy as np
import pytest

from ogrg_robot import language, reference
from ogrg_robot.language.query import Cell, Extreme, Relation
from ogrg_robot.sim import scenes

PACKAGE = Path(reference.__file__).parent
USERS_FORBIDDEN = ("grounders", "model", "language")


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            found.add(node.module)
            found |= {f"{node.module}.{a.name}" for a in node.names}
    return found


def test_no_grounder_model_or_language_module_imports_it_and_it_imports_none_of_them():
    for part in USERS_FORBIDDEN:
        for path in (PACKAGE / part).rglob("*.py"):
            assert not any(m == "ogrg_robot.reference" or m.startswith("ogrg_robot.reference.")
                           for m in _imports(path)), f"{path} imports the reference definitions"
    own = _imports(PACKAGE / "reference.py")
    assert not [m for m in own if any(m.startswith(f"ogrg_robot.{p}") for p in USERS_FORBIDDEN)], own
    assert not [m for m in own if m.startswith("ogrg_robot.") and m != "ogrg_robot.sim.spec"
                and not m.startswith("ogrg_robot.sim.spec.")], own


def test_worked_cases():
    # Workspace x 0.38..0.72 (cuts at 0.4933, 0.6067), y -0.18..0.18 (cuts at -0.06, 0.06).
    assert reference.cell((0.70, 0.15))[:2] == ("top", "left")
    assert reference.cell((0.40, -0.10))[:2] == ("bottom", "right")
    assert reference.cell((0.55, 0.0)) == ("middle", "center", pytest.approx(0.0567, abs=1e-3))
    # The demo scene: the sponge at (0.58, 0); a bottle straight towards the robot is below it.
    assert reference.direction((0.58, 0.0), (0.43, 0.0)) == ("below", pytest.approx(math.radians(22.5)))
    assert reference.direction((0.58, 0.0), (0.44, -0.12))[0] == "lower_right"
    assert reference.direction((0.58, 0.0), (0.68, 0.10))[0] == "upper_left"
    assert reference.direction((0.5, 0.0), (0.5, 0.1))[0] == "left"  # +y is the image's left
    points = [(0.5, 0.10), (0.5, 0.0), (0.5, -0.12)]
    assert reference.clear_rank(points, "left", 2) == 1 and reference.clear_rank(points, "right", 1) == 2
    with pytest.raises(reference.Unclear):
        reference.clear_rank([(0.5, 0.0), (0.6, 0.01)], "left", 1)  # 1 cm apart: too close to call
    with pytest.raises(reference.Unclear):
        reference.in_direction((0.5, 0.0), [(0.6, 0.0414)], "above")  # 112.5 degrees: between above and upper left
    assert reference.in_direction((0.5, 0.0), [(0.6, 0.1), (0.4, 0.0)], "upper_left") == 0
    demo = [reference.Placed(p.name, p.x, p.y) for p in scenes.demo_scene().objects]
    assert reference.target_index(demo, "sponge") == 1
    assert reference.target_index(demo, "mustard_bottle", sector="below", of="sponge") == 0
    assert reference.target_index(demo, "mustard_bottle", "top", 1) == 3
    with pytest.raises(reference.Unclear):
        reference.target_index(demo, "mustard_bottle", "bottom", 1)  # 0.43 against 0.44 m: too close to call
    with pytest.raises(reference.Unclear):
        reference.target_index(demo, "mustard_bottle")  # three of them: which?


def _reference_answer(query: language.Query, objects, reference_id: int | None) -> int | None:
    """The reference's answer for a generated Abs or Rel query (an instance id), or None where it is unclear."""
    cands = [o for o in objects if query.noun.matches(o.name) and o.instance_id != reference_id]
    points = [(o.position[0], o.position[1]) for o in cands]
    where = query.where
    try:
        if isinstance(where, Cell):
            i = reference.in_cell(points, where.row, where.col)
        elif isinstance(where, Extreme):
            i = reference.clear_rank(points, where.side, 1)
        else:
            assert isinstance(where, Relation)
            ref = next(o for o in objects if o.instance_id == reference_id)
            p_ref = (ref.position[0], ref.position[1])
            if where.direction == "nearest":
                i = reference.clear_nearest(p_ref, points)
            else:
                i = reference.in_direction(p_ref, points, where.direction)
    except reference.Unclear:
        return None
    return cands[i].instance_id


def test_it_agrees_with_the_generator_wherever_its_answer_is_clear():
    checked = {"abs": 0, "rel": 0}
    for seed in range(150):
        rng = np.random.default_rng([19, seed])
        objects = scenes.spec_objects(scenes.random_scene(rng, int(rng.integers(4, 8)), duplicates=True))
        for kind in ("abs", "rel"):
            for target in (o.instance_id for o in objects):
                ins = language.describe(objects, target, kind, rng)
                if ins is None:
                    continue
                answer = _reference_answer(language.parse(ins.text), objects, ins.reference)
                if answer is not None:
                    assert answer == ins.target, (ins.text, objects)
                    checked[kind] += 1
    assert checked["abs"] > 300 and checked["rel"] > 300, checked
