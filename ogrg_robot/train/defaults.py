"""The training defaults of `ogrg train`, per task and preset family: the one place they are set.

``ogrg train --help`` prints them from this table (``describe``), and ``defaults_for`` gives the values a
run takes for each option left out. Importing this module imports neither torch nor the model.

paper: the paper's settings (Sec. IV-A: AdamW 5e-5, polynomial decay; RGS 26 epochs of batch 4 per GPU on 8
V100s at 416x416). Weight decay and the poly power are not given in the paper; 0.01 and 0.9 are LAVT's, which
OGRG builds on. tiny: what trains on a laptop CPU (rga/mgn on `ogrg collect` scenes, rgs on the simulated
fixture in minutes). The input size is always the preset's (416 paper, 224 tiny) unless --image-size says.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from ogrg_robot.errors import OgrgError

TASKS = ("rga", "mgn", "rgs")
FAMILIES = ("tiny", "paper")  # a preset's family is its name before the first "-" (tiny-nodepth: tiny)


@dataclass(frozen=True)
class TrainDefaults:
    epochs: int
    batch_size: int  # per process (per GPU under torchrun)
    lr: float  # AdamW
    weight_decay: float = 0.01
    poly_power: float = 0.9  # polynomial learning-rate decay
    workers: int = 0  # data loader worker processes per process
    checkpoint_every: int = 200  # steps between resumable checkpoints
    log_interval: int = 10  # steps between log lines
    max_grad_norm: float | None = 1.0  # gradient clipping; None: none


DEFAULTS: dict[tuple[str, str], TrainDefaults] = {
    ("rga", "tiny"): TrainDefaults(epochs=50, batch_size=12, lr=2e-4),
    ("rga", "paper"): TrainDefaults(epochs=50, batch_size=12, lr=5e-5),
    ("mgn", "tiny"): TrainDefaults(epochs=50, batch_size=32, lr=1e-3),
    ("mgn", "paper"): TrainDefaults(epochs=50, batch_size=32, lr=5e-5),
    ("rgs", "tiny"): TrainDefaults(epochs=30, batch_size=8, lr=1e-3, workers=2, checkpoint_every=500,
                                   log_interval=20, max_grad_norm=None),
    ("rgs", "paper"): TrainDefaults(epochs=26, batch_size=4, lr=5e-5, workers=2, checkpoint_every=500,
                                    log_interval=20, max_grad_norm=None),
}


def family(preset: str) -> str:
    base = preset.split("-")[0]
    if base not in FAMILIES:
        raise OgrgError(f"unknown model preset '{preset}': use paper or tiny, optionally with -nodepth, "
                        "-unidirectional, -db or -nopos")
    return base


def defaults_for(task: str, preset: str) -> TrainDefaults:
    if task not in TASKS:
        raise OgrgError(f"unknown task '{task}'; choose rga, mgn or rgs")
    return DEFAULTS[task, family(preset)]


def short_float(value: float) -> str:
    """1e-3, 5e-5, 0.01: a learning rate as people write it."""
    return f"{value:.0e}".replace("e-0", "e-") if isinstance(value, float) and value < 1e-2 else str(value)


def describe(field: str, fmt: Callable[[float], str] = short_float) -> str:
    """The defaults of one option for every task and family, e.g. "rga 2e-4, mgn 1e-3, rgs 1e-3 (tiny); ...".

    A value the same for every task is said once per family; the same for all, once.
    """
    per_family = []
    for fam in FAMILIES:
        values = [fmt(getattr(DEFAULTS[task, fam], field)) for task in TASKS]
        if len(set(values)) == 1:
            per_family.append(f"{values[0]} ({fam})")
        else:
            per_family.append(", ".join(f"{task} {v}" for task, v in zip(TASKS, values)) + f" ({fam})")
    if len({p.rsplit(" (", 1)[0] for p in per_family}) == 1:
        return per_family[0].rsplit(" (", 1)[0]
    return "; ".join(per_family)
