"""The grounder's and the MGN's inference options: one frozen config, shared by `trial`, `eval` and `replay`.

Every option of ``ogrg eval`` that changes what the models answer lives here, so that the same flags
give the same masks and grasps in a trial, an evaluation or a replay. Importing this module imports
neither torch nor the models (the CLI builds the config before loading anything).

    views         test-time views whose mask probabilities are averaged (VIEWS; the wrapper
                  ``views.FlipViewsGrounder``): "flips" for RGA models, "none" for RGS
    relations     how Rel instructions are grounded (RELATIONS): "geometric" for RGA, "network" for RGS
    one_region    keep only the likeliest connected region of the thresholded mask
    region_rule   how that region is chosen (REGION_RULES)
    mask_threshold  the mask probability threshold; None: the checkpoint's
    mgn_pick      how the MGN's grasp is chosen from its affordances (MGN_PICKS)
    input_view    what the models see (INPUT_VIEWS): "canonical" re-draws the frame from the look-down
                  camera they learned from (ogrg_robot.canonical; the frame as is when it already comes
                  from it), "camera" gives them the camera's own frame

``views`` and ``relations`` left as None take the default of the loaded model's task (TASK_DEFAULTS):
an RGS model's grasp maps come from the first view and the whole instruction's run.
"""

from __future__ import annotations

from dataclasses import dataclass

from ogrg_robot.errors import OgrgError

# Test-time views: "h" mirrors the image left-right, "v" turns it upside down (top-down camera: both are
# scenes the model could have seen). The first view is the frame itself. Chosen on the validation scenes:
# 84.98 avg oIoU with "mirror", 85.93 with "flips".
VIEWS: dict[str, tuple[str, ...]] = {"none": ("",), "mirror": ("", "h"), "flips": ("", "h", "v", "hv")}

# Rel instructions ("the mustard bottle below the sponge"). "geometric": the network grounds the reference
# ("the sponge") and the target's noun ("the mustard bottle", which lights up each instance of it), and the
# relation is applied to their base-frame positions from depth, as the instruction language defines it
# (ogrg_robot.language): the candidate that fits it best is the mask. "network": the paper's end-to-end
# grounding of the whole instruction. Chosen on the validation scenes: see docs/results.md.
RELATIONS = ("geometric", "network")

# "mean": the surest region on average; "mass": the one holding the most probability, which favours a
# large, half-sure region (a neighbour of the named object). On the validation scenes "mean" scored 86.99
# avg oIoU against 85.93, and named the Rel instructions' object in 85.5% against 82.4%.
REGION_RULES = ("mean", "mass")

# "checked": the best-scoring of the MGN's distinct grasps on the mask's interior whose open hand meets
# nothing on the way down; "argmax": the paper's rule, the best anywhere on the mask.
MGN_PICKS = ("checked", "argmax")

# "canonical": the frame re-projected into the training camera through depth and T_base_camera (any camera
# pose); "camera": the frame as the camera took it (the paper's).
INPUT_VIEWS = ("canonical", "camera")
# What runs the networks: PyTorch, PyTorch in bfloat16 on the CPU (torch.autocast: matrix products and
# convolutions in bf16, normalisations and softmax in fp32; for CPUs with bf16 instructions, e.g. AVX512-BF16),
# or ONNX Runtime (model/onnx_backend.py).
BF16_BACKEND = "torch-bf16"  # model/bf16.py
BACKENDS = ("torch", BF16_BACKEND, "onnx")

# The defaults of the options that depend on the model's task: (views, relations).
TASK_DEFAULTS: dict[str, tuple[str, str]] = {"rga": ("flips", "geometric"), "rgs": ("none", "network")}


def _check_choice(flag: str, value: str | None, choices: tuple[str, ...] | dict[str, tuple[str, ...]]) -> None:
    if value is not None and value not in choices:
        raise OgrgError(f"unknown --{flag} '{value}'; choose one of {', '.join(choices)}")


@dataclass(frozen=True)
class InferenceConfig:
    """How the grounder and the MGN turn network outputs into a mask and a grasp (see the module docstring)."""

    views: str | None = None  # VIEWS key; None: TASK_DEFAULTS of the model's task
    relations: str | None = None  # RELATIONS; None: TASK_DEFAULTS of the model's task
    one_region: bool = True
    region_rule: str = "mean"  # REGION_RULES
    mask_threshold: float | None = None  # None: the checkpoint's (0.4 for the shipped grounding model)
    mgn_pick: str = "checked"  # MGN_PICKS
    input_view: str = "canonical"  # INPUT_VIEWS
    backend: str = "torch"  # BACKENDS: the same masks and grasps (tests/test_inference_equivalence.py)

    def __post_init__(self) -> None:
        _check_choice("views", self.views, VIEWS)
        _check_choice("relations", self.relations, RELATIONS)
        _check_choice("region-rule", self.region_rule, REGION_RULES)
        _check_choice("mgn-pick", self.mgn_pick, MGN_PICKS)
        _check_choice("input-view", self.input_view, INPUT_VIEWS)
        _check_choice("backend", self.backend, BACKENDS)
        if self.mask_threshold is not None and not 0.0 < self.mask_threshold < 1.0:
            raise OgrgError(f"--mask-threshold {self.mask_threshold} is not a probability: "
                            "give a value between 0 and 1")

    def views_for(self, task: str) -> str:
        """The views for a model of ``task``: these, else the task's default."""
        return self.views or TASK_DEFAULTS[task][0]

    def relations_for(self, task: str) -> str:
        """How a model of ``task`` grounds Rel instructions: this, else the task's default."""
        return self.relations or TASK_DEFAULTS[task][1]

    def threshold_for(self, checkpoint_threshold: float) -> float:
        """The mask threshold: this, else the checkpoint's."""
        return checkpoint_threshold if self.mask_threshold is None else self.mask_threshold


DEFAULT_INFERENCE = InferenceConfig()  # the shipped inference

# The named settings of `--inference`: "shipped" is today's default (every addition of ours), "paper" the
# paper's own rule at each step where ours differ: the network grounds the whole Rel instruction, one view,
# every mask region, the MGN's argmax. Both keep the canonical view, which leaves a frame from the training
# camera untouched (`--input-view camera` is the paper's for other cameras).
INFERENCE_SETTINGS: dict[str, InferenceConfig] = {
    "shipped": DEFAULT_INFERENCE,
    "paper": InferenceConfig(views="none", relations="network", one_region=False, mgn_pick="argmax"),
}


def named_inference(name: str) -> InferenceConfig:
    """The config of a named inference setting (INFERENCE_SETTINGS); an unknown name is refused by name."""
    if name not in INFERENCE_SETTINGS:
        raise OgrgError(f"unknown --inference '{name}'; choose one of {', '.join(INFERENCE_SETTINGS)}")
    return INFERENCE_SETTINGS[name]
