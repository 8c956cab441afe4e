"""Instructions name exactly one object: generation, parsing, spatial meaning, errors; and the scenes behind them."""

from __future__ import annotations

import math
import re
from collections import Counter

import numpy as np
import pytest

from ogrg_robot import language
from ogrg_robot.errors import OgrgError
from ogrg_robot.perception import SceneObject
from ogrg_robot.sim import catalog, scenes
from ogrg_robot.sim.spec import WORKSPACE_X, WORKSPACE_Y


def objs(*items) -> list[SceneObject]:
    """SceneObjects from (name, x, y) triples, instance ids 10, 11, ..."""
    return [SceneObject(10 + i, name, (x, y, 0.03)) for i, (name, x, y) in enumerate(items)]


def sampled_scenes(count: int, seed: int = 0):
    for index in range(count):
        rng = np.random.default_rng([seed, index])
        n = int(rng.integers(1, 8))
        duplicates = [False, True, min(3, n)][index % 3]
        yield rng, scenes.spec_objects(scenes.random_scene(rng, n, duplicates))


# --- every generated instruction resolves to exactly its target --------------------------------


def test_every_generated_instruction_resolves_to_its_target():
    made = Counter()
    for rng, objects in sampled_scenes(120):
        for o in objects:
            for kind in language.KINDS:
                ins = language.describe(objects, o.instance_id, kind, rng)
                if ins is None:
                    continue
                made[kind] += 1
                assert ins.kind == kind and ins.target == o.instance_id
                assert language.resolve(ins.text, objects) == o.instance_id, ins.text
                assert (ins.reference is not None) == (kind == "rel")
    # Every kind is exercised many times (with duplicates, attr kinds are often impossible).
    assert min(made.values()) > 100, made


def test_generate_covers_all_targets_and_is_deterministic():
    rng_objects = list(sampled_scenes(20, seed=7))
    texts_a = [language.generate(o, np.random.default_rng(i)) for i, (_, o) in enumerate(rng_objects)]
    texts_b = [language.generate(o, np.random.default_rng(i)) for i, (_, o) in enumerate(rng_objects)]
    assert texts_a == texts_b
    assert all(t is not None for t in texts_a)


def test_generate_restricted_to_targets():
    objects = objs(("apple", 0.45, 0.10), ("apple", 0.66, -0.12), ("apple", 0.55, 0.0), ("sponge", 0.45, -0.12))
    for seed in range(20):
        ins = language.generate(objects, np.random.default_rng(seed), kind="abs", targets=[11])
        assert ins is not None and ins.target == 11 and "apple" in ins.text


# --- the generated words mean what they say (checked independently of the predicates) ----------


def _image_angle(ref: SceneObject, t: SceneObject) -> float:
    """Degrees CCW from image right, image up = base +x, image right = base -y."""
    return math.degrees(math.atan2(t.position[0] - ref.position[0], -(t.position[1] - ref.position[1])))


DIRECTION_WORDS = [  # (words in the text, sector centre in degrees)
    (r"(upper|top) left of", 135), (r"(upper|top) right of", 45), (r"(lower|bottom) left of", -135),
    (r"(lower|bottom) right of", -45), (r"(?<!upper )(?<!top )(?<!lower )(?<!bottom )left of", 180),
    (r"(?<!upper )(?<!top )(?<!lower )(?<!bottom )right of", 0), (r"\babove\b", 90),
    (r"\b(below|under|beneath)\b", -90),
]


def test_relation_words_match_the_geometry():
    checked = 0
    for rng, objects in sampled_scenes(150, seed=3):
        by_id = {o.instance_id: o for o in objects}
        ins = language.generate(objects, rng, kind="rel")
        if ins is None:
            continue
        target, ref = by_id[ins.target], by_id[ins.reference]
        for pattern, centre in DIRECTION_WORDS:
            if re.search(pattern, ins.text):
                diff = (_image_angle(ref, target) - centre + 180) % 360 - 180
                assert abs(diff) < 22.5, (ins.text, diff)
                checked += 1
                break
        else:
            assert re.search(r"(nearest|closest|next) to", ins.text), ins.text
            same = [o for o in objects if o.name == target.name and o is not ref]
            d = {o.instance_id: math.dist(o.position[:2], ref.position[:2]) for o in same}
            assert min(d, key=d.get) == target.instance_id
        # The reference is named by words that fit it.
        assert catalog.get(ref.name).category in ins.text
    assert checked > 50


def test_absolute_words_match_the_geometry():
    (x0, x1), (y0, y1) = WORKSPACE_X, WORKSPACE_Y
    thirds_x = (x0 + (x1 - x0) / 3, x0 + 2 * (x1 - x0) / 3)
    thirds_y = (y0 + (y1 - y0) / 3, y0 + 2 * (y1 - y0) / 3)
    checked = 0
    for rng, objects in sampled_scenes(200, seed=5):
        by_id = {o.instance_id: o for o in objects}
        ins = language.generate(objects, rng, kind="abs")
        if ins is None:
            continue
        t = by_id[ins.target]
        x, y = t.position[:2]
        peers = [o for o in objects if catalog.get(o.name).category == catalog.get(t.name).category]
        text = ins.text
        if "leftmost" in text:
            assert y == max(o.position[1] for o in peers)
        elif "rightmost" in text:
            assert y == min(o.position[1] for o in peers)
        elif "topmost" in text or "uppermost" in text:
            assert x == max(o.position[0] for o in peers)
        elif "bottommost" in text:
            assert x == min(o.position[0] for o in peers)
        else:
            if re.search(r"\b(top|upper)\b", text):
                assert x > thirds_x[1]
            if re.search(r"\b(bottom|lower)\b", text):
                assert x < thirds_x[0]
            if re.search(r"\bleft\b", text):
                assert y > thirds_y[1]
            if re.search(r"\bright\b", text):
                assert y < thirds_y[0]
        checked += 1
    assert checked > 150


# --- resolving hand-written instructions ----------------------------------------------------------


def test_demo_scene_names_the_bottle_below_the_sponge():
    spec = scenes.demo_scene()
    objects = scenes.spec_objects(spec)
    bottles = [o for o in objects if o.name == "mustard_bottle"]
    assert 2 <= len(bottles) <= 3 and sum(o.name == "sponge" for o in objects) == 1
    answer = objects[spec.tags["target_index"]]
    assert language.resolve(spec.tags["instruction"], objects) == answer.instance_id
    assert language.resolve("pass the mustard bottle below the sponge", objects) == answer.instance_id
    # The paper's other wordings on the same layout name the other bottles.
    lower_right = language.resolve("pass the mustard bottle that is to the lower right of the sponge", objects)
    upper_left = language.resolve("the mustard bottle to the upper left of the sponge", objects)
    assert len({answer.instance_id, lower_right, upper_left}) == 3


@pytest.mark.parametrize(
    "text, expected",
    [
        ("the bottom center dice", 11),
        ("the dice at the top left of the workspace", 10),
        ("grasp the dice in the upper left corner", 10),
        ("the banana at the middle right of the workspace", 13),
        ("the leftmost dice", 10),
        ("pick up the rightmost dice", 12),
        ("the dice on the left side", 10),
        ("the topmost dice", 10),
        ("the dice in the top row", 10),
        ("hand me the dice in the center", 12),
        ("the red cup", 14),
        ("the green cylinder", 15),
        ("the yellow elongated object", 13),
        ("the green cup to the upper right of the red cup", 15),
        ("the banana to the lower right of the green cup", 13),
        ("the dice closest to the banana", 12),
        ("Pass me the cup that is to the upper left of the banana!", 15),
    ],
)
def test_resolve_hand_written(text, expected):
    objects = objs(
        ("dice", 0.68, 0.15),   # 10: top left
        ("dice", 0.41, 0.0),    # 11: bottom center
        ("dice", 0.55, -0.02),  # 12: middle center
        ("banana", 0.55, -0.14),  # 13: middle right
        ("red_cup", 0.44, 0.14),  # 14: bottom left
        ("green_cup", 0.66, -0.02),  # 15: top center
    )
    assert language.resolve(text, objects) == expected


def test_orange_is_a_colour_before_a_noun_and_the_fruit_as_the_noun():
    objects = objs(("orange", 0.45, 0.1), ("peach", 0.6, 0.0), ("screwdriver", 0.5, -0.1))
    assert language.resolve("the orange", objects) == 10
    assert language.resolve("the orange screwdriver", objects) == 12
    assert language.resolve("the peach", objects) == 11
    with pytest.raises(OgrgError, match="2 objects match 'the orange sphere object'"):
        language.resolve("the orange sphere", objects)
    assert language.resolve("the leftmost orange sphere", objects) == 10


# --- errors say what is wrong -------------------------------------------------------------------


DEMO = scenes.spec_objects(scenes.demo_scene())


@pytest.mark.parametrize(
    "text, message",
    [
        ("", r"^the instruction is empty: say which object to pick, e\.g\. "),
        ("   ", r"^the instruction is empty"),
        ("pass me the", r"^the instruction is empty"),
        ("pass me the giraffe", r"^no object in the catalog matches 'giraffe'; known categories: .*mustard bottle"),
        ("the red cup", r"^no red cup in the scene \(the scene holds: mustard bottle x3, sponge\)"),
        ("pass the banana", r"^no banana in the scene"),
        ("pass the mustard bottle",
         r"^3 objects match 'the mustard bottle'; add a colour, position or a reference object$"),
        ("the mustard bottle above the sponge", r"^no mustard bottle above the sponge"),
        ("the mustard bottle below the apple", r"^no apple in the scene to relate to"),
        ("the sponge below the mustard bottle", r"^3 objects match the reference 'the mustard bottle'"),
        # "shiny" does not change the target (#19): dropped, and the three mustard bottles are still too many.
        ("the shiny mustard bottle", r"^3 objects match 'the mustard bottle'"),
        ("the mustard bottle below the giraffe", r"no object in the catalog matches 'giraffe'.*reference"),
        ("the top left mustard bottle below the sponge", r"both a workspace position and a reference object"),
    ],
)
def test_errors_are_one_clear_line(text, message):
    with pytest.raises(OgrgError, match=message) as err:
        language.resolve(text, DEMO)
    assert "\n" not in str(err.value)


def test_objects_off_the_workspace_are_never_named_but_still_ruled_out():
    # Two apples on the workspace and one that rolled off it (below the bottom edge, x < 0.38).
    objects = objs(("apple", 0.50, 0.10), ("apple", 0.65, -0.10), ("apple", 0.20, 0.15), ("sponge", 0.60, 0.12))
    rng = np.random.default_rng(0)
    for kind in language.KINDS:
        assert language.describe(objects, 12, kind, rng) is None
    for _ in range(30):
        ins = language.generate(objects, rng)
        assert ins.target != 12 and ins.reference != 12
        assert language.resolve(ins.text, objects) == ins.target
    # The rolled-away apple still counts: it is the bottommost, so this names it, not apple 10.
    assert language.resolve("the bottommost apple", objects) == 12


def test_describe_returns_none_when_no_unique_description_exists():
    objects = objs(("apple", 0.50, 0.0), ("apple", 0.50, 0.0 + 1e-4))  # two apples at one spot
    for kind in language.KINDS:
        assert language.describe(objects, 10, kind, np.random.default_rng(0)) is None


# --- scenes ---------------------------------------------------------------------------------


def _outline(p) -> np.ndarray:
    """Points on the object's footprint outline and inside it (base frame x, y), straight from the catalog."""
    obj = catalog.get(p.name)
    if obj.geometry == "box":
        hx, hy = obj.size[0] / 2, obj.size[1] / 2
        gx, gy = np.meshgrid(np.linspace(-hx, hx, 15), np.linspace(-hy, hy, 15))
        local = np.column_stack([gx.ravel(), gy.ravel()])
    elif obj.geometry == "capsule":  # lying down: points within r of its axis
        r, length = obj.size
        gx, gy = np.meshgrid(np.linspace(-length / 2 - r, length / 2 + r, 41), np.linspace(-r, r, 11))
        local = np.column_stack([gx.ravel(), gy.ravel()])
        local = local[np.hypot(np.clip(np.abs(local[:, 0]) - length / 2, 0, None), local[:, 1]) <= r + 1e-9]
    else:
        r = obj.size[0]
        a = np.linspace(0, 2 * np.pi, 72, endpoint=False)
        local = np.concatenate([np.column_stack([s * r * np.cos(a), s * r * np.sin(a)]) for s in (0.0, 0.5, 1.0)])
    c, s = math.cos(p.yaw), math.sin(p.yaw)
    return local @ np.array([[c, s], [-s, c]]) + np.array([p.x, p.y])


def test_random_scene_is_deterministic_per_seed():
    a = scenes.random_scene(np.random.default_rng(42), 6, True, background=3)
    b = scenes.random_scene(np.random.default_rng(42), 6, True, background=3)
    c = scenes.random_scene(np.random.default_rng(43), 6, True, background=3)
    assert a == b and a.background == 3
    assert a != c


@pytest.mark.slow
def test_random_scene_places_objects_apart_inside_the_workspace_with_room_for_fingers():
    for index in range(60):
        rng = np.random.default_rng(index)
        n = int(rng.integers(2, 8))
        spec = scenes.random_scene(rng, n, [False, True, min(3, n)][index % 3])
        outlines = [_outline(p) for p in spec.objects]
        for pts in outlines:
            assert pts[:, 0].min() >= WORKSPACE_X[0] - 1e-6 and pts[:, 0].max() <= WORKSPACE_X[1] + 1e-6
            assert pts[:, 1].min() >= WORKSPACE_Y[0] - 1e-6 and pts[:, 1].max() <= WORKSPACE_Y[1] + 1e-6
        for i, p in enumerate(spec.objects):
            for j in range(i + 1, len(spec.objects)):
                gap = np.min(np.linalg.norm(outlines[i][:, None] - outlines[j][None], axis=2))
                assert gap >= scenes.MIN_GAP - 2e-3, (spec.objects[i], spec.objects[j], gap)
            # The open Panda fingers (outer faces 7 cm from the centre, 3 cm wide) come down around p
            # without touching another object: across its narrow side, or some way round if round or square.
            obj = catalog.get(p.name)
            if obj.geometry == "capsule":
                closings = [p.yaw + math.pi / 2]
            elif obj.geometry == "box" and abs(obj.size[0] - obj.size[1]) > 0.01:
                closings = [p.yaw + (0.0 if obj.size[0] < obj.size[1] else math.pi / 2)]
            else:
                closings = [p.yaw + k * math.pi / 12 for k in range(12)]
            others = np.concatenate([outlines[j] for j in range(len(spec.objects)) if j != i]) - np.array([p.x, p.y])

            def strip_is_free(closing: float) -> bool:
                u = np.array([math.cos(closing), math.sin(closing)])
                across, along = others @ u, others @ np.array([-u[1], u[0]])
                return not np.any((np.abs(across) < 0.07) & (np.abs(along) < 0.015))

            assert any(strip_is_free(c) for c in closings), (p, spec.objects)


def test_random_scene_duplicates_and_names():
    rng = np.random.default_rng(1)
    assert len({p.name for p in scenes.random_scene(rng, 7, False).objects}) == 7
    names = [p.name for p in scenes.random_scene(rng, 6, 3).objects]
    assert sorted(Counter(names).values()) == [1, 1, 1, 3]
    for _ in range(10):
        counts = Counter(p.name for p in scenes.random_scene(rng, 5, True).objects)
        assert max(counts.values()) >= 2
    pool = ["apple", "banana", "sponge"]
    assert {p.name for p in scenes.random_scene(rng, 3, False, names=pool).objects} == set(pool)
    with pytest.raises(OgrgError, match="unknown object 'giraffe'"):
        scenes.random_scene(rng, 2, False, names=["giraffe", "apple"])


def test_grasp_eval_scene_follows_the_paper_protocol():
    for n in (4, 7):
        spec = scenes.grasp_eval_scene(np.random.default_rng(n), "banana", n, background=21)
        names = Counter(p.name for p in spec.objects)
        assert names["banana"] == 3 and len(spec.objects) == n
        assert max(c for k, c in names.items() if k != "banana") == 1  # distinct distractors
        assert spec.drop_height > 0 and spec.background == 21
    assert scenes.grasp_eval_scene(5, "apple", 7) == scenes.grasp_eval_scene(5, "apple", 7)
    with pytest.raises(ValueError):
        scenes.grasp_eval_scene(0, "apple", 5)
