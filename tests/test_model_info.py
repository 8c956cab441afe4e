"""`ogrg model info`: the paper preset has the paper's size; every part is counted."""

import re

import pytest

from ogrg_robot.model.info import measure, model_info


def _millions(table: str, row: str) -> float:
    match = re.search(rf"^{row}\s+[\d,]+\s+([\d.]+)M", table, re.MULTILINE)
    assert match, f"no '{row}' row in:\n{table}"
    return float(match.group(1))


@pytest.mark.slow
@pytest.mark.parametrize("task", ["rga", "rgs"])
def test_paper_preset_is_about_240m_parameters(task):
    table = model_info("paper", task)
    total = _millions(table, "total" if task == "rga" else "OGRG total")
    assert abs(total - 240.0) / 240.0 < 0.15, table
    assert abs(_millions(table, "OGRG total") - 240.0) / 240.0 < 0.15, table
    # Swin-B and bert-base dimensions are where the parameters are.
    assert 85 < _millions(table, "visual") < 90 and 105 < _millions(table, "language") < 112


@pytest.mark.slow
@pytest.mark.parametrize("preset", ["tiny", "tiny-db", "paper"])
def test_the_parts_count_every_parameter_of_the_built_models_once(preset):
    """Counted independently, over the whole models' parameters: a part left out or counted twice shows."""
    import torch

    from ogrg_robot.model.mgn import MGN
    from ogrg_robot.model.ogrg import OGRG

    info = measure(preset)
    with torch.device("meta"):
        ogrg = OGRG(info.config, load_pretrained=False)
        mgn = MGN(info.config.mgn, load_pretrained=False)
    assert info.ogrg_params == sum(p.numel() for p in ogrg.parameters())
    assert info.params["mgn"] == sum(p.numel() for p in mgn.parameters())


@pytest.mark.slow
def test_parts_and_macs_are_counted():
    info = measure("tiny")
    assert set(info.params) == {"visual", "language", "depth", "aligners", "head", "mgn"}
    assert all(n > 0 for n in info.params.values())
    assert 22e6 < info.params["language"] < 23e6  # all-MiniLM-L6-v2 without its pooler
    assert info.macs["ogrg"] > 1e8 and info.macs["mgn"] > 1e7
    nodepth = measure("tiny-nodepth")
    assert "depth" in nodepth.params and nodepth.params["depth"] == 0
    assert nodepth.macs["ogrg"] < info.macs["ogrg"]


@pytest.mark.slow
def test_paper_costs_more_than_tiny():
    assert measure("paper").macs["ogrg"] > 20 * measure("tiny").macs["ogrg"]
