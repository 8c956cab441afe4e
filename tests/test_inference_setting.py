"""`--inference paper|shipped`: one named setting for `eval`, `trial` and `replay`; single options override it."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from ogrg_robot.cli import app
from ogrg_robot.cli import evaluate as cli_eval
from ogrg_robot.cli import replay as cli_replay
from ogrg_robot.cli import trial as cli_trial
from ogrg_robot.cli.options import inference_config
from ogrg_robot.errors import OgrgError
from ogrg_robot.model.inference_config import DEFAULT_INFERENCE, InferenceConfig

PAPER_FLAGS = ["--relations", "network", "--views", "none", "--all-regions", "--mgn-pick", "argmax"]
COMMANDS = {"eval": ["eval"], "trial": ["trial", "-i", "pass the sponge"], "replay": ["replay", "some-trial"]}


@pytest.fixture
def requests(monkeypatch) -> dict:
    """Each command's request, captured instead of run."""
    seen: dict = {}
    monkeypatch.setattr(cli_eval, "run_eval_command", lambda request: seen.setdefault("eval", request) and 0)
    monkeypatch.setattr(cli_trial, "run_trial_command", lambda request: seen.setdefault("trial", request) and 0)
    monkeypatch.setattr(cli_replay, "run_replay", lambda request: seen.setdefault("replay", request) and 0)
    return seen


def _inference(requests: dict, command: str, *flags: str):
    requests.clear()
    result = CliRunner().invoke(app, [*COMMANDS[command], *flags])
    assert result.exit_code == 0, result.output
    return requests[command].inference


@pytest.mark.parametrize("command", list(COMMANDS))
def test_paper_setting_is_the_four_options(requests, command):
    paper = _inference(requests, command, "--inference", "paper")
    assert paper == _inference(requests, command, *PAPER_FLAGS)
    assert paper == InferenceConfig(views="none", relations="network", one_region=False, mgn_pick="argmax")
    assert paper != DEFAULT_INFERENCE


@pytest.mark.parametrize("command", list(COMMANDS))
def test_shipped_setting_is_todays_default(requests, command):
    # InferenceConfig() is what every command built before --inference existed, with no option given.
    assert _inference(requests, command) == _inference(requests, command, "--inference", "shipped") == InferenceConfig()


def test_options_beside_a_setting_override_it(requests):
    got = _inference(requests, "eval", "--inference", "paper", "--one-region", "--views", "flips")
    assert got == InferenceConfig(views="flips", relations="network", one_region=True, mgn_pick="argmax")
    got = _inference(requests, "trial", "--inference", "shipped", "--all-regions", "--mgn-pick", "argmax",
                     "--input-view", "camera", "--region-rule", "mass", "--mask-threshold", "0.45")
    assert got == InferenceConfig(one_region=False, mgn_pick="argmax", input_view="camera", region_rule="mass",
                                  mask_threshold=0.45)


def test_an_unknown_setting_is_a_one_line_error():
    with pytest.raises(OgrgError, match=r"^unknown --inference 'ours'; choose one of shipped, paper$"):
        inference_config(inference="ours")


def test_help_names_the_setting_and_the_override():
    output = CliRunner().invoke(app, ["eval", "--help"], env={"TERMINAL_WIDTH": "300"}).output
    text = " ".join(output.replace("│", " ").split())  # the help's box drawn away
    assert "--inference" in text and "paper (the paper's: --relations network --views none --all-regions" in text
    assert "given beside it overrides that one step" in text


def test_every_inference_field_is_an_option():
    # inference_config names each field: a new one must get its option (and its place in the settings) too.
    import dataclasses

    assert {f.name for f in dataclasses.fields(InferenceConfig)} == {
        "views", "relations", "one_region", "region_rule", "mask_threshold", "mgn_pick", "input_view", "backend"}
