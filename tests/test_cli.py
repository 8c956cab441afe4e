"""The `ogrg` command as a user runs it: help, the README's first trial, clear one-line errors."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

OGRG = str(Path(sys.executable).parent / "ogrg")


def run(*args: str, data_dir: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    env = {**os.environ, "OGRG_DATA_DIR": str(data_dir)}
    return subprocess.run([OGRG, *args], capture_output=True, text=True, env=env, timeout=timeout)


def test_help_lists_the_commands(tmp_path):
    proc = run("--help", data_dir=tmp_path)
    assert proc.returncode == 0
    for command in ("trial", "collect", "train", "eval", "replay", "calibrate", "trials", "rig", "model"):
        assert command in proc.stdout


@pytest.mark.slow
def test_readme_trial_grasps_the_right_bottle_and_is_recorded(tmp_path):
    proc = run("trial", "--instruction", "pass the mustard bottle below the sponge", data_dir=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "method: ogrg+mgn" in proc.stdout  # the shipped model is the simulated rig's default
    assert "right object; grasped" in proc.stdout
    assert "pybullet build time" not in proc.stdout
    (recording,) = (tmp_path / "recordings").glob("*.rrd")
    report = run("trials", "report", "--json", data_dir=tmp_path)
    assert report.returncode == 0 and '"n": 1' in report.stdout.replace("  ", " ")
    replay = run("replay", recording.stem, "--headless", data_dir=tmp_path)
    assert replay.returncode == 0 and "grasp_success" in replay.stdout


@pytest.mark.slow
def test_bad_input_gives_one_line_errors(tmp_path):
    for args, words in [
        (("trial", "--instruction", ""), "instruction is empty"),
        (("trial", "--instruction", "pass the giraffe", "--grounder", "oracle"), "giraffe"),
        (("trial", "--instruction", "pass the giraffe", "--grounder", "model"), "giraffe"),  # not a guess
        (("trial", "--instruction", "pass the mustard bottle", "--grounder", "oracle"), "3 objects match"),
        (("trial", "--instruction", "pass the red cup", "--rig", str(tmp_path / "none.toml")), "does not exist"),
        (("trial", "--instruction", "x", "--checkpoint", str(tmp_path / "bad.safetensors"), "--grounder", "model"),
         "checkpoint"),
        (("model", "export", str(tmp_path), str(tmp_path / "run.safetensors")), "no training checkpoint"),
    ]:
        if "bad.safetensors" in " ".join(args):
            (tmp_path / "bad.safetensors").write_bytes(b"not a checkpoint")
        proc = run(*args, data_dir=tmp_path)
        assert proc.returncode != 0
        assert words in proc.stderr, (args, proc.stderr)
        assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1, proc.stderr


@pytest.mark.slow
def test_unknown_option_values_give_one_line_errors(tmp_path):
    for args, words in [
        (("eval", "--views", "sideways"), "unknown --views 'sideways'; choose one of none, mirror, flips"),
        (("eval", "--protocol", "grounding", "--relations", "telepathy"), "unknown --relations 'telepathy'"),
        (("trial", "-i", "pass the sponge", "--region-rule", "biggest"), "unknown --region-rule 'biggest'"),
        (("trial", "-i", "pass the sponge", "--task", "rgb"), "unknown task 'rgb'"),
        (("replay", "some-trial", "--mgn-pick", "best"), "unknown --mgn-pick 'best'"),
        (("eval", "--backend", "tflite"), "unknown --backend 'tflite'; choose one of torch, torch-bf16, onnx"),
        (("eval", "--mask-threshold", "1.5"), "--mask-threshold 1.5 is not a probability"),
        (("train", "--task", "rgb", "--data", str(tmp_path)), "unknown task 'rgb'"),
        (("train", "--task", "mgn", "--data", str(tmp_path), "--freeze-text"), "--freeze-text is for --task rga"),
        (("eval", "--domain", "shifted", "--vary", "light"), "--vary 'light': name factors from pose"),
        (("eval", "--vary", "lighting"), "--vary lighting draws factors from a domain: add --domain shifted"),
        (("collect", "--out", str(tmp_path / "s"), "--domain", "lab"), "--domain takes clean, training or shifted"),
    ]:
        proc = run(*args, data_dir=tmp_path)
        assert proc.returncode != 0
        assert words in proc.stderr, (args, proc.stderr)
        assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1, proc.stderr


class _Captured(Exception):
    """Raised by a stand-in trainer with the TrainConfig it was given."""


def _capture_config(*args, **kwargs):
    raise _Captured(next(a for a in (*args, *kwargs.values()) if type(a).__name__ == "TrainConfig"))


def _stated_defaults(help_text: str, option: str) -> dict[tuple[str, str], float]:
    """{(task, preset family): value} from the "Default: ..." that ``option``'s help states."""
    from ogrg_robot.train.defaults import FAMILIES, TASKS

    line = next(line for line in help_text.splitlines() if f" {option} " in line)
    spec = re.search(r"Default: (.+?)\.\s*│", line).group(1)
    stated = {}
    for part in spec.split("; "):
        family = re.search(r"\((\w+)\)$", part)
        families = [family.group(1)] if family else list(FAMILIES)
        values = re.sub(r"\s*\(\w+\)$", "", part)
        per_task = dict(re.findall(r"(\w+) ([\d.e-]+)", values)) if " " in values else dict.fromkeys(TASKS, values)
        for fam in families:
            stated.update({(task, fam): float(v) for task, v in per_task.items()})
    return stated


def test_train_help_states_the_defaults_each_task_trains_with(tmp_path, monkeypatch):
    from typer.testing import CliRunner

    from ogrg_robot.cli import app
    from ogrg_robot.train import rga, rgs

    env = {**os.environ, "TERMINAL_WIDTH": "400"}
    help_text = subprocess.run([OGRG, "train", "--help"], check=True, capture_output=True, text=True, env=env).stdout
    options = {"--epochs": "epochs", "--batch-size": "batch_size", "--lr": "lr", "--weight-decay": "weight_decay",
               "--poly-power": "poly_power", "--workers": "workers", "--checkpoint-every": "checkpoint_every"}
    stated = {option: _stated_defaults(help_text, option) for option in options}
    assert stated["--lr"][("rga", "tiny")] == 2e-4 and stated["--lr"][("mgn", "tiny")] == 1e-3
    for name in ("train_grounding", "train_mgn"):
        monkeypatch.setattr(rga, name, _capture_config)
    monkeypatch.setattr(rgs, "train_rgs", _capture_config)
    for task in ("rga", "mgn", "rgs"):
        for preset in ("tiny", "paper-nodepth"):
            result = CliRunner().invoke(app, ["train", "--task", task, "--preset", preset, "--data", str(tmp_path),
                                              "--out", str(tmp_path / "run")])
            assert isinstance(result.exception, _Captured), result.output
            (cfg,) = result.exception.args
            family = preset.split("-")[0]
            for option, field in options.items():
                assert getattr(cfg, field) == stated[option][task, family], (task, preset, option)
    # `ogrg rgs train` is the same command, with the same defaults.
    result = CliRunner().invoke(app, ["rgs", "train", "--data", str(tmp_path), "--out", str(tmp_path / "run")])
    (cfg,) = result.exception.args
    assert (cfg.epochs, cfg.batch_size, cfg.lr) == (30, 8, 1e-3)


@pytest.mark.slow
def test_an_eval_rows_inference_options_reproduce_in_a_trial(tmp_path, monkeypatch):
    """The flags of an evaluation row, given to `ogrg trial`, give its mask and grasp on the same frame."""
    import numpy as np
    from typer.testing import CliRunner

    from ogrg_robot import services as svc
    from ogrg_robot.cli import app
    from ogrg_robot.cli import evaluate as cli_eval
    from ogrg_robot.cli import trial as cli_trial
    from ogrg_robot.evaluate import _instruction_for, open_eval_rig, paper_case
    from ogrg_robot.model.inference_config import InferenceConfig
    from ogrg_robot.rig import PANDA_HOME_Q
    from trials.ledger import Ledger

    requests = {}
    monkeypatch.setattr(cli_eval, "run_eval_command", lambda request: requests.setdefault("eval", request) and 0)
    monkeypatch.setattr(cli_trial, "run_trial_command", lambda request: requests.setdefault("trial", request) and 0)
    row = ["--views", "mirror", "--relations", "network", "--region-rule", "mass", "--mask-threshold", "0.45",
           "--mgn-pick", "argmax"]
    assert CliRunner().invoke(app, ["eval", "--protocol", "paper", "--cases", "6", *row]).exit_code == 0
    assert CliRunner().invoke(app, ["trial", "-i", "the instruction", *row]).exit_code == 0
    inference = InferenceConfig(views="mirror", relations="network", region_rule="mass", mask_threshold=0.45,
                                mgn_pick="argmax")
    assert requests["eval"].inference == requests["trial"].inference == inference

    case = paper_case(2, seed=4242)  # a Rel case: the relations option matters
    rig = open_eval_rig()
    try:
        rig.world.start_case(case.spec, np.asarray(PANDA_HOME_Q))
        instruction = _instruction_for(case, rig.truth.objects(), np.random.default_rng([4242, case.index, 1])).text
        frame = rig.camera.capture()
        evaluated = cli_eval.services_factory(requests["eval"])(rig)
        trial_request = requests["trial"]
        choice = svc.resolve_choice(trial_request.grounder, trial_request.grasp, trial_request.task)
        tried = cli_trial.trial_services(rig, choice, trial_request, Ledger(tmp_path / "ledger.sqlite"), tmp_path)
    finally:
        rig.close()
    assert evaluated.predictor.name == tried.predictor.name == "mgn-argmax"
    a, b = evaluated.grounder.ground(frame, instruction), tried.grounder.ground(frame, instruction)
    assert np.array_equal(a.mask, b.mask) and np.array_equal(a.score, b.score) and a.mask.any()
    grasp_a, grasp_b = evaluated.predictor.predict(frame, a), tried.predictor.predict(frame, b)
    assert (grasp_a.u, grasp_a.v, grasp_a.angle, grasp_a.depth) == (grasp_b.u, grasp_b.v, grasp_b.angle, grasp_b.depth)
    # The options are not the shipped inference's: its scores on this frame differ.
    shipped = svc.make_grounder("model", None).ground(frame, instruction)
    assert not np.array_equal(shipped.score, a.score)


@pytest.mark.slow
def test_cases_per_setting_puts_that_many_cases_in_every_cell_of_the_grasp_table(tmp_path):
    import json

    from ogrg_robot.evaluate import PAPER_SETTINGS

    out = tmp_path / "eval.json"
    proc = run("eval", "--protocol", "paper", "--cases-per-setting", "2", "--seed", "4242", "--grounder", "oracle",
               "--grasp", "geometric", "--workers", "1", "--json", str(out), data_dir=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    cells = json.loads(out.read_text())["settings"]
    expected = {f"{bg}/{n}-obj/{kind}" for bg, n, kind in PAPER_SETTINGS}
    assert set(cells) == expected and all(cell["n"] == 2 for cell in cells.values())
    refused = run("eval", "--protocol", "grounding", "--cases-per-setting", "2", data_dir=tmp_path)
    assert refused.returncode == 2 and "--cases-per-setting is for the grasp protocols" in refused.stderr
    assert len(refused.stderr.strip().splitlines()) == 1
