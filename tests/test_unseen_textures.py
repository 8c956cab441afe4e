"""Unseen backgrounds from held-out texture families (issue #22): tables unlike any training one, old ones kept."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ogrg_robot.errors import OgrgError
from ogrg_robot.sim import textures
from ogrg_robot.sim.textures import (
    FAMILIES,
    HELDOUT_BACKGROUNDS,
    HELDOUT_FAMILIES,
    HELDOUT_FAMILY_BACKGROUNDS,
    HELDOUT_FAMILY_START,
    MUTED_SATURATION_MAX,
    MUTED_VALUE,
    TRAIN_BACKGROUNDS,
    background_pool,
    family,
    texture_image,
)

OGRG = str(Path(sys.executable).parent / "ogrg")

# sha256 of texture_image(index).tobytes() (512 x 512 x 3 uint8) as the generators before the held-out families
# made them: computed by loading `git show HEAD:ogrg_robot/sim/textures.py` (the commit the families were added
# on) as a module and hashing its images. Every index below HELDOUT_FAMILY_START must keep its image: scenes
# collected and models trained on them, and the paper-protocol figures, depend on it.
HEAD_DIGESTS = {
    0: "e35e0bad1e7a851c21a2a0650929344cd46d50ba5894eb01fe58acba3badd945",  # wood (training)
    1: "42731b80a58c019ae518b3f4fe0520fbdc7fc86a5e06ad9c7a131aaa86b3267e",  # checker (training)
    2: "72b7f2aaf9541bfb34cd7ab619ad373c0924e064bdebc3943af8084d55d5a192",  # noise (training)
    3: "3a52c93430e6629477894be9b23c915d357c032ba0aa047da97851b318a4d740",  # stripes (training)
    4: "eae269118d0a05d5e205254a305b572399f934efd6bdd3b596830f86e9ccceda",  # tiles (training)
    5: "a228d282a392d6cbd92df18553cce39877b4b84a22556ad2922f5748db2100ca",  # speckle (training)
    19: "a3722d63a56681f6d3cf72fbc3b75be9ba16e46fecfc4edfd3cd6792a680891c",  # checker (training)
    20: "4a137311a4ecedaf2a921ba63251cc7ffc4a2e038c3b8546dd4ab7dd9520fe93",  # noise (held-out seed)
    29: "310f5bf7edef2e895c47209fdaf509087fac74883c27627649f8abfcb4abffbf",  # speckle (held-out seed)
    100: "428eee24acd84c3936c126ce88cf495ea9575f95cbb843ba4cb32c9c5030df3d",  # tiles (object randomizer's table)
    449: "5ab6d0cd4169960ebb7ba60bb322018e8e7d7fde9def955862851ec49ccf380f",  # speckle (shifted domain's table)
}
UINT8_SLACK = 1.5 / 89  # a pixel's HSV after rounding to uint8, at the darkest value allowed (0.35 * 255 = 89)


def _saturation_value(img: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    rgb = img.astype(np.float64) / 255.0
    value = rgb.max(axis=2)
    saturation = (value - rgb.min(axis=2)) / np.maximum(value, 1e-9)
    return saturation, value


def test_training_and_held_out_seed_images_are_unchanged():
    changed = [i for i, digest in HEAD_DIGESTS.items() if hashlib.sha256(texture_image(i).tobytes()).hexdigest()
               != digest]
    assert not changed, f"texture indices {changed} no longer draw the image they drew before"


@pytest.mark.slow
def test_every_held_out_family_renders_muted_patterns_of_its_own():
    assert {family(i) for i in HELDOUT_FAMILY_BACKGROUNDS} == set(HELDOUT_FAMILIES)
    assert not set(HELDOUT_FAMILIES) & set(FAMILIES)
    images = {i: texture_image(i) for i in HELDOUT_FAMILY_BACKGROUNDS}
    for index, img in images.items():
        assert img.shape == (textures.SIZE, textures.SIZE, 3) and img.dtype == np.uint8, index
        saturation, value = _saturation_value(img)
        assert saturation.max() <= MUTED_SATURATION_MAX + UINT8_SLACK, (index, family(index), saturation.max())
        assert MUTED_VALUE[0] - UINT8_SLACK <= value.min() and value.max() <= MUTED_VALUE[1] + UINT8_SLACK, index
        assert value.std() > 0.01, (index, family(index))  # a pattern, not a plain table
    for name in HELDOUT_FAMILIES:  # two seeds of one family: two different tables
        first, second = (images[i] for i in HELDOUT_FAMILY_BACKGROUNDS if family(i) == name)
        assert not np.array_equal(first, second), name


def test_held_out_families_are_deterministic_by_index_at_any_size():
    for index in HELDOUT_FAMILY_BACKGROUNDS[:len(HELDOUT_FAMILIES)]:
        small = texture_image(index, size=96)
        assert small.shape == (96, 96, 3)
        assert np.array_equal(small, texture_image(index, size=96)), family(index)


def test_the_muted_bounds_are_the_ones_training_colours_are_drawn_from():
    rng = np.random.default_rng(0)
    for _ in range(300):  # _muted is what every training family's colours come from (wood aside: brown)
        base = textures._muted(rng)
        for colour in (base, textures._muted(rng, like=base)):
            saturation, value = _saturation_value(np.round(colour * 255)[None, None, :])
            assert saturation.max() <= MUTED_SATURATION_MAX + UINT8_SLACK
            assert MUTED_VALUE[0] - UINT8_SLACK <= value.min() <= MUTED_VALUE[1] + UINT8_SLACK


def test_the_families_pool_is_disjoint_from_everything_training_can_draw():
    from ogrg_robot.sim.collect import CollectConfig, sample_spec
    from ogrg_robot.sim.randomize import RANGES, TRAINING, Factors, sample_looks

    families = set(HELDOUT_FAMILY_BACKGROUNDS)
    assert families == set(background_pool("heldout-families")) and min(families) == HELDOUT_FAMILY_START
    randomizer_tables = {i for ranges in RANGES.values() for i in range(*ranges.table_textures)}
    for drawn_elsewhere in (set(TRAIN_BACKGROUNDS), set(HELDOUT_BACKGROUNDS), randomizer_tables):
        assert not families & drawn_elsewhere
        assert {family(i) for i in drawn_elsewhere} <= set(FAMILIES)
    drawn = {sample_spec(CollectConfig(out_dir=Path(".")), np.random.default_rng([0, i])).background
             for i in range(60)}
    assert drawn <= set(TRAIN_BACKGROUNDS)  # collect's default
    tables = {sample_looks((0, i), TRAINING, Factors(table_texture=True)).table_texture for i in range(300)}
    assert tables and all(t is not None and t < HELDOUT_FAMILY_START for t in tables)
    with pytest.raises(OgrgError, match="unknown background pool 'held-out'"):
        background_pool("held-out")


@pytest.mark.slow
def test_families_change_only_the_unseen_cells_tables():
    from ogrg_robot.evaluate import PAPER_SETTINGS, paper_case

    unseen_families = set()
    for index in range(10 * len(PAPER_SETTINGS)):
        seeds, families = paper_case(index, 4242), paper_case(index, 4242, "families")
        assert (seeds.setting, seeds.kind) == (families.setting, families.kind)
        assert seeds.spec.objects == families.spec.objects  # the same objects at the same poses
        assert (seeds.spec.seed, seeds.spec.drop_height) == (families.spec.seed, families.spec.drop_height)
        if seeds.setting.startswith("seen/"):
            assert families.spec.background == seeds.spec.background
        else:
            assert seeds.spec.background in HELDOUT_BACKGROUNDS
            assert families.spec.background in HELDOUT_FAMILY_BACKGROUNDS
            unseen_families.add(family(families.spec.background))
    assert len(unseen_families) >= 4  # the unseen cells are spread over the held-out families
    with pytest.raises(OgrgError, match="choose seeds or families"):
        paper_case(3, 4242, "bogus")


@pytest.mark.slow
def test_families_keep_each_unseen_cases_instruction():
    """The instruction is drawn from the objects after they settle: the table's texture must not move them."""
    from ogrg_robot.evaluate import _instruction_for, open_eval_rig, paper_case
    from ogrg_robot.rig import PANDA_HOME_Q

    rig = open_eval_rig(None)
    for index in (3, 5):  # unseen/4-obj/abs and unseen/7-obj/rel
        said = []
        for case in (paper_case(index, 4242), paper_case(index, 4242, "families")):
            rig.world.start_case(case.spec, np.asarray(PANDA_HOME_Q))
            instruction = _instruction_for(case, rig.truth.objects(), np.random.default_rng([4242, index, 1]))
            said.append(None if instruction is None else instruction.text)
        assert said[0] == said[1], (index, said)


def _ogrg(*args: str, data_dir: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "OGRG_DATA_DIR": str(data_dir), "OGRG_TEXTURE_CACHE": str(data_dir / "textures")}
    return subprocess.run([OGRG, *args], capture_output=True, text=True, env=env, timeout=300)


@pytest.mark.slow
def test_bad_background_options_fail_in_one_line(tmp_path):
    for args, words in [
        (("eval", "--unseen-backgrounds", "bogus"), "--unseen-backgrounds 'bogus': choose seeds or families"),
        (("eval", "--protocol", "mixed", "--unseen-backgrounds", "families"), "is for --protocol paper"),
        (("collect", "--out", str(tmp_path / "s"), "--backgrounds", "bogus"),
         "--backgrounds takes train, heldout, heldout-families, got 'bogus'"),
        (("collect", "--out", str(tmp_path / "s"), "--backgrounds", "heldout-families", "--objects", "all"),
         "leave table-texture out of --objects"),
    ]:
        proc = _ogrg(*args, data_dir=tmp_path)
        assert proc.returncode != 0
        assert words in proc.stderr, (args, proc.stderr)
        assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1, proc.stderr


@pytest.mark.slow
def test_collect_writes_test_scenes_on_held_out_families(tmp_path):
    out = tmp_path / "scenes"
    proc = _ogrg("collect", "--out", str(out), "--scenes", "2", "--grasps-per-scene", "0", "--backgrounds",
                 "heldout-families", "--protocol-share", "0.5", data_dir=tmp_path)
    assert proc.returncode == 0, proc.stderr
    scenes = sorted(out.glob("scene_*.npz"))
    assert len(scenes) == 2
    for path in scenes:
        data = np.load(path)
        assert int(data["background"]) in HELDOUT_FAMILY_BACKGROUNDS, path.name
        assert json.loads(str(data["instructions"])), path.name  # usable as grounding test scenes
