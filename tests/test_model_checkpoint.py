"""Checkpoints: a round trip gives identical outputs; anything that does not match is refused in one line."""

import json

import pytest
import torch
from safetensors.torch import load_file, save_file

from ogrg_robot.errors import OgrgError
from ogrg_robot.model.checkpoint import load_mgn, load_ogrg, save_checkpoint
from ogrg_robot.model.config import preset_config
from ogrg_robot.model.info import example_inputs
from ogrg_robot.model.mgn import build_mgn
from ogrg_robot.model.ogrg import build_ogrg

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    torch.manual_seed(0)
    config = preset_config("tiny", "rgs", image_size=64)
    model = build_ogrg(config)
    mgn = build_mgn(preset_config("tiny").mgn)
    # Make every tensor non-trivial (gates, batch-norm statistics) so that a lost tensor shows.
    with torch.no_grad():
        for m in (model, mgn):
            for t in list(m.parameters()) + [b for b in m.buffers() if b.is_floating_point()]:
                t.add_(torch.rand_like(t) * 0.1)
    model.eval(), mgn.eval()
    path = save_checkpoint(tmp_path_factory.mktemp("ckpt") / "tiny-rgs", config, ogrg=model, mgn=mgn)
    return path, config, model, mgn


@pytest.mark.slow
def test_round_trip_gives_identical_outputs(saved):
    path, config, model, mgn = saved
    assert path.suffix == ".safetensors" and path.with_suffix(".json").is_file()
    assert json.loads(path.with_suffix(".json").read_text())["config"]["name"] == "tiny"
    loaded, loaded_config = load_ogrg(path, expect="tiny")
    assert loaded_config == config
    ogrg_in, mgn_in = example_inputs(config, batch=2)
    ogrg_in = (torch.randn_like(ogrg_in[0]), torch.randn_like(ogrg_in[1]), torch.randint(1000, 5000, (2, 20)),
               ogrg_in[3])
    with torch.no_grad():
        a, b = model(*ogrg_in), loaded(*ogrg_in)
    for key in a:
        assert torch.equal(a[key], b[key]), key
    loaded_mgn, _ = load_mgn(path)
    x = (torch.randn(1, 3, 64, 64), torch.randn(1, 1, 64, 64), torch.ones(1, 1, 64, 64))
    with torch.no_grad():
        assert torch.equal(mgn(*x), loaded_mgn(*x))


@pytest.mark.parametrize("expect,words", [("tiny-nodepth", "use_depth"), ("tiny-unidirectional", "bidirectional"),
                                          ("paper", "widths")])
def test_a_checkpoint_for_another_preset_is_refused(saved, expect, words):
    path = saved[0]
    with pytest.raises(OgrgError) as err:
        load_ogrg(path, expect=expect)
    message = str(err.value)
    assert "\n" not in message and words in message and "'tiny'" in message


def test_the_other_task_is_refused(saved):
    with pytest.raises(OgrgError, match="task"):
        load_ogrg(saved[0], expect=preset_config("tiny", "rga", image_size=64))


def test_tampered_tensors_are_refused(saved, tmp_path):
    path = saved[0]
    from safetensors import safe_open

    with safe_open(str(path), framework="pt") as f:
        meta = f.metadata()
    tensors = load_file(str(path))
    key = next(k for k in tensors if k.endswith("q_v.weight"))
    tensors[key] = torch.zeros(3, 3)
    bad = tmp_path / "bad.safetensors"
    save_file(tensors, str(bad), metadata=meta)
    with pytest.raises(OgrgError, match="shape of"):
        load_ogrg(bad)
    del tensors[key]
    save_file(tensors, str(bad), metadata=meta)
    with pytest.raises(OgrgError, match="missing"):
        load_ogrg(bad)


def test_files_that_are_not_ogrg_checkpoints_are_refused(tmp_path):
    plain = tmp_path / "plain.safetensors"
    save_file({"w": torch.zeros(2)}, str(plain))
    with pytest.raises(OgrgError, match="not an OGRG checkpoint"):
        load_ogrg(plain)
    junk = tmp_path / "junk.safetensors"
    junk.write_bytes(b"not a checkpoint at all")
    with pytest.raises(OgrgError, match="not a readable"):
        load_ogrg(junk)
    with pytest.raises(OgrgError, match="does not exist"):
        load_ogrg(tmp_path / "missing.safetensors")


def test_a_grounding_only_checkpoint_has_no_mgn(tmp_path):
    config = preset_config("tiny", "rga", image_size=64)
    path = save_checkpoint(tmp_path / "g.safetensors", config, ogrg=build_ogrg(config))
    with pytest.raises(OgrgError, match="no MGN"):
        load_mgn(path)
