"""The checkpoints that ship in the package load offline and drive a simulated pick end to end."""

from __future__ import annotations

import pytest

from ogrg_robot import services
from ogrg_robot.loop import run_trial
from ogrg_robot.model.checkpoint import read_checkpoint
from ogrg_robot.rig import open_rig, sim_config
from ogrg_robot.sim import scenes


def test_shipped_checkpoints_are_small_and_describe_their_model():
    for path in (services.SHIPPED_GROUNDER, services.SHIPPED_MGN, services.SHIPPED_RGS):
        assert path.stat().st_size < 30e6
        config, meta, _ = read_checkpoint(path)
        assert config.name == "tiny"
    for path in (services.SHIPPED_GROUNDER, services.SHIPPED_RGS):
        assert read_checkpoint(path)[1]["text_weights"] == "source"
    assert read_checkpoint(services.SHIPPED_RGS)[0].task == "rgs"


@pytest.mark.slow
def test_rgs_trial_takes_its_grasp_from_the_shipped_rgs_maps_on_the_simulated_rig():
    rig = open_rig(sim_config(), scene=scenes.demo_scene())
    try:
        svc = services.build_services(rig, services.resolve_choice("auto", "auto", "rgs"))
        outcome = run_trial(rig, svc, "pass the sponge", until_verify=True)
        assert outcome.grounding_correct and outcome.grasp_success, outcome.summary
    finally:
        rig.close()


@pytest.mark.slow
@pytest.mark.parametrize("instruction", ["pass the sponge", "pick up the green sponge", scenes.DEMO_INSTRUCTION])
def test_shipped_model_grounds_and_grasps_the_named_object_in_the_demo_scene(instruction):
    rig = open_rig(sim_config(), scene=scenes.demo_scene())
    try:
        svc = services.build_services(rig, services.Choice("model", "mgn", "rga"))
        outcome = run_trial(rig, svc, instruction, until_verify=True)
        assert outcome.grounding_correct, outcome.summary
        assert outcome.grasp_success, outcome.summary
    finally:
        rig.close()


def test_the_rgs_grasp_comes_from_an_rgs_model_never_from_the_oracle():
    from ogrg_robot.errors import OgrgError

    assert services.resolve_choice("auto", "rgs", "rga") == ("model", "rgs", "rgs")
    assert services.resolve_choice("auto", "auto", "rgs") == ("model", "rgs", "rgs")
    with pytest.raises(OgrgError, match="use --grounder model"):
        services.resolve_choice("oracle", "auto", "rgs")


def test_auto_is_the_shipped_model_on_the_simulated_rig_and_the_oracle_only_when_asked():
    assert services.resolve_choice("auto", "auto", "rga") == ("model", "mgn", "rga")
    assert services.resolve_choice("auto", "auto", "rga", simulated=False) == ("model", "mgn", "rga")
    assert services.resolve_choice("oracle", "auto", "rga") == ("oracle", "geometric", "rga")
