"""Paraphrased training language (#19): describe(..., paraphrase=True) says each generated instruction in one of
ten or more templates per kind, and every paraphrase reads back as its plain instruction's query."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ogrg_robot import language
from ogrg_robot.language import paraphrase
from ogrg_robot.language.query import KINDS
from ogrg_robot.sim import catalog, scenes


def _scenes(count: int):
    for i in range(count):
        rng = np.random.default_rng([4242, i])
        yield scenes.spec_objects(scenes.random_scene(rng, int(rng.integers(3, 8)), duplicates=bool(i % 2)))


def test_every_kind_has_ten_templates_and_every_template_reads_as_the_plain_instruction():
    assert all(len(paraphrase.TEMPLATES[k]) >= 10 for k in KINDS)
    checked = dict.fromkeys(KINDS, 0)
    for s, objects in enumerate(_scenes(40)):
        for o in objects:
            for kind in KINDS:
                plain = language.describe(objects, o.instance_id, kind, np.random.default_rng([s, o.instance_id]))
                if plain is None:
                    continue
                query = language.parse(plain.text)
                for t, template in enumerate(paraphrase.TEMPLATES[kind]):
                    rng = np.random.default_rng([s, o.instance_id, t])
                    for _ in range(3):  # each template draws its words: several draws
                        text = paraphrase.render(template, query, rng)
                        assert language.parse(text) == query, (plain.text, text)
                        assert language.resolve(text, objects) == o.instance_id, (plain.text, text)
                        checked[kind] += 1
    assert all(n > 500 for n in checked.values()), checked


def test_describe_paraphrases_name_the_plain_target_and_vary():
    texts: dict[str, set[str]] = {k: set() for k in KINDS}
    for s, objects in enumerate(_scenes(30)):
        for o in objects:
            for kind in KINDS:
                seed = [s, o.instance_id, 7]
                plain = language.describe(objects, o.instance_id, kind, np.random.default_rng(seed))
                said = language.describe(objects, o.instance_id, kind, np.random.default_rng(seed), paraphrase=True)
                assert (plain is None) == (said is None)
                if plain is None or said is None:
                    continue
                assert (said.kind, said.target, said.reference) == (plain.kind, plain.target, plain.reference)
                assert language.parse(said.text) == language.parse(plain.text), (plain.text, said.text)
                texts[kind].add(said.text)
    for kind, kind_texts in texts.items():
        assert len(kind_texts) > 100, kind
    # Not the generator's words: polite requests, spoken relations, other nouns, the place said first.
    everything = " ".join(t for kind_texts in texts.values() for t in kind_texts)
    for words in ("could you", "i'd like", "mug", "in front of", "behind", "on the far", ", the "):
        assert words in everything, words


def test_the_default_output_is_unchanged():
    for s, objects in enumerate(_scenes(10)):
        a = language.generate(objects, np.random.default_rng([s, 1]))
        b = language.generate(objects, np.random.default_rng([s, 1]), paraphrase=False)
        c = language.generate(objects, np.random.default_rng([s, 1]), paraphrase=True)
        assert a == b
        assert a is not None and c is not None
        assert (c.kind, c.target) == (a.kind, a.target)  # drawn after the plain text: same object, same kind


def test_the_generator_still_writes_the_pinned_instructions():
    # tests/data/generated_readings.json: what the generator wrote over 90 seeded scenes before paraphrases
    # existed (tests/data/make_generated_readings.py draws them the same way); the default must still write them.
    pinned = json.loads((Path(__file__).parent / "data" / "generated_readings.json").read_text())
    names = [o.name for o in catalog.CATALOG]
    written = 0
    for index, scene in enumerate(pinned):
        rng = np.random.default_rng([19, index])
        if index % 3 == 2:
            spec = scenes.grasp_eval_scene(rng, names[index % len(names)], (4, 7)[index % 2])
        else:
            spec = scenes.random_scene(rng, int(rng.integers(2, 8)), [False, True][index % 2])
        objects = scenes.spec_objects(spec)
        texts = [ins.text for o in objects for kind in KINDS
                 if (ins := language.describe(objects, o.instance_id, kind, rng)) is not None]
        assert texts == [text for text, _, _ in scene["readings"]], index
        written += len(texts)
    assert written > 1000


def test_collect_paraphrases_writes_paraphrased_instructions_that_name_their_targets(tmp_path):
    from ogrg_robot.perception import SceneObject
    from ogrg_robot.sim.collect import CollectConfig, collect

    for paraphrases in (False, True):
        out = tmp_path / str(paraphrases)
        assert collect(CollectConfig(out_dir=out, scenes=3, grasps_per_scene=1, paraphrases=paraphrases),
                       progress=False) == 3
    plain: list[str] = []
    said: list[str] = []
    for index in range(3):
        for folder, texts in (("False", plain), ("True", said)):
            scene = np.load(tmp_path / folder / f"scene_{index:06d}.npz")
            objects = [SceneObject(o["instance_id"], o["name"], tuple(o["position"]))
                       for o in json.loads(str(scene["objects"]))]
            for ins in json.loads(str(scene["instructions"])):
                assert language.resolve(ins["text"], objects) == ins["target"], ins["text"]
                texts.append(ins["text"])
    assert len(said) >= 8 and not set(said) & set(plain)
