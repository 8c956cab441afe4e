"""Every preset, task and ablation builds and gives outputs of the documented shapes."""

import pytest
import torch

from ogrg_robot.errors import OgrgError
from ogrg_robot.model.config import preset_config, shallow_config
from ogrg_robot.model.info import example_inputs
from ogrg_robot.model.mgn import build_mgn
from ogrg_robot.model.ogrg import RGA_OUTPUTS, RGS_OUTPUTS, build_ogrg

pytestmark = pytest.mark.usefixtures("one_torch_thread")
ABLATIONS = ["", "-nodepth", "-unidirectional", "-db", "-nodepth-unidirectional"]


def _check(config, batch=2):
    model = build_ogrg(config).eval()
    ogrg_in, mgn_in = example_inputs(config, batch=batch)
    with torch.no_grad():
        out = model(*ogrg_in)
    names = RGS_OUTPUTS if config.task == "rgs" else RGA_OUTPUTS
    assert tuple(out) == names
    s = config.image_size
    for name in names:
        assert out[name].shape == (batch, 1, s, s), name
        assert torch.isfinite(out[name]).all()
    return model


@pytest.mark.slow
@pytest.mark.parametrize("task", ["rga", "rgs"])
@pytest.mark.parametrize("ablation", ABLATIONS)
def test_tiny_outputs(task, ablation):
    config = preset_config("tiny" + ablation, task, image_size=64)
    model = _check(config)
    assert (model.depth is None) == ("nodepth" in ablation)
    assert model.config.max_tokens == (20 if task == "rgs" else 25)


@pytest.mark.slow
@pytest.mark.parametrize("task", ["rga", "rgs"])
@pytest.mark.parametrize("ablation", ["", "-unidirectional", "-db", "-nodepth"])
def test_paper_widths_outputs(task, ablation):
    # The paper preset's widths (Swin-B dims, 768-wide BERT, ResNet-18) with one block per stage.
    config = shallow_config(preset_config("paper" + ablation, task), image_size=64)
    assert config.swin.embed_dim == 128 and config.text.hidden_size == 768
    _check(config, batch=1)


@pytest.mark.parametrize("preset", ["tiny", "paper"])
def test_mgn_affordance_shape(preset):
    config = preset_config(preset)
    mgn = build_mgn(shallow_config(config, image_size=64).mgn if preset == "paper" else config.mgn).eval()
    s = mgn.config.image_size
    with torch.no_grad():
        a = mgn.affordance(torch.randn(2, 3, s, s), torch.randn(2, 1, s, s), torch.ones(2, 1, s, s))
    assert a.shape == (2, 6, s, s)
    assert float(a.min()) >= 0.0 and float(a.max()) <= 1.0


def test_presets_have_the_paper_settings():
    paper = preset_config("paper", "rgs")
    assert paper.image_size == 416 and paper.max_tokens == 20
    assert paper.swin.depths == (2, 2, 18, 2) and paper.swin.num_heads == (4, 8, 16, 32)
    assert paper.text.hidden_size == 768 and paper.text.num_layers == 12
    assert paper.depth.widths == (64, 128, 256, 512) and paper.depth.blocks == (2, 2, 2, 2)
    assert preset_config("paper", "rga").max_tokens == 25
    assert preset_config("tiny").image_size == 224


def test_the_wrong_input_size_is_refused_clearly():
    config = preset_config("tiny", image_size=64)
    model = build_ogrg(config)
    ogrg_in, _ = example_inputs(preset_config("tiny", image_size=96))
    with pytest.raises(OgrgError, match="built for 64x64"):
        model(*ogrg_in)


@pytest.mark.parametrize("name", ["huge", "tiny-nodepht", "tiny-"])
def test_unknown_names_are_refused(name):
    with pytest.raises(OgrgError):
        preset_config(name)


@pytest.mark.slow
@pytest.mark.parametrize("task", ["rga", "rgs"])
@pytest.mark.parametrize("ablation", ["", "-unidirectional", "-db", "-nodepth"])
def test_images_shared_by_several_texts_give_the_outputs_of_repeated_images(task, ablation):
    """The grounder's batch (texts x views) passes each view once: the outputs match each row run on its own."""
    config = preset_config("tiny" + ablation, task, image_size=64)
    torch.manual_seed(0)
    model = build_ogrg(config).eval()
    for p in model.parameters():  # nothing zero-initialised, so every part (gates, position...) counts
        if not p.any():
            p.data.normal_(0.0, 0.05)
    model.text.bert.embeddings.word_embeddings.weight.data.normal_(0.0, 1.0)  # words far apart
    s, views = config.image_size, 2
    image, depth = torch.randn(views, 3, s, s), torch.randn(views, 1, s, s) if config.use_depth else None
    # Three texts per image, two of them the same words: rows are text-major (text t, view v at t * views + v).
    words = torch.tensor([[101, 1996, 5992, 102, 0], [101, 1996, 5992, 102, 0], [101, 2417, 102, 0, 0]])
    ids = words.repeat_interleave(views, dim=0)
    attn = (ids > 0).long()
    with torch.no_grad():
        shared = model(image, depth, ids, attn, texts_per_image=3)
        shared_feats = model.features(image, depth, ids, attn, texts_per_image=3)
        for row in range(ids.shape[0]):
            one = (image[row % views][None], None if depth is None else depth[row % views][None],
                   ids[row][None], attn[row][None])
            for name, out in model(*one).items():
                torch.testing.assert_close(shared[name][row], out[0], rtol=1e-4, atol=1e-5, msg=name)
            for part, stages in vars(model.features(*one)).items():
                for i, f in enumerate(stages):
                    torch.testing.assert_close(getattr(shared_feats, part)[i][row], f[0], rtol=1e-4, atol=1e-5,
                                               msg=f"{part}[{i}]")
        with pytest.raises(OgrgError, match="2 images for 6 texts at 2 texts per image"):
            model(image, depth, ids, attn, texts_per_image=2)
    # Rows given another row's text or image would fail above: the differences are far above the tolerance.
    assert (shared_feats.text_in[0][0] - shared_feats.text_in[0][4]).abs().max() > 1e-3
    assert (shared_feats.visual_in[0][0] - shared_feats.visual_in[0][1]).abs().max() > 1e-2
