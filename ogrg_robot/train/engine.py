"""A small, generic training engine shared by RGS, RGA and MGN training.

``train(model, loss_fn, dataset, cfg)`` runs AdamW with polynomial learning-rate decay,
writes resumable checkpoints, shows a tqdm bar with the loss, and runs as distributed data
parallel when launched under ``torchrun`` (RANK / WORLD_SIZE / LOCAL_RANK in the
environment; NCCL on GPUs, gloo on CPUs). Only rank 0 writes files.

Checkpoints live in ``<out_dir>/checkpoint/``:
- ``model.safetensors``: the weights (with the model's config as JSON metadata, when given);
- ``trainer_state.pt``: optimizer, scheduler, step and epoch, saved with tensors
  and plain Python values only, so it loads with ``torch.load(..., weights_only=True)``;
- ``trainer_state.json``: step, epoch, last loss and the TrainConfig, for people.
Each checkpoint is written to a temporary folder and renamed into place, so a job killed
while saving leaves the previous checkpoint whole.

Resuming (``cfg.resume``) restores all of it and continues at the next step with the same
data order: each epoch's order is a function of (seed, epoch) and the batches already
consumed in the interrupted epoch are skipped; random ops in a step draw from a stream
seeded by (seed, step, rank).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ogrg_robot.errors import OgrgError

CHECKPOINT_DIR = "checkpoint"
WEIGHTS_FILE = "model.safetensors"
STATE_FILE = "trainer_state.pt"
STATE_JSON = "trainer_state.json"
LOG_FILE = "train_log.jsonl"
CONFIG_METADATA_KEY = "ogrg_config"


@dataclass
class TrainConfig:
    out_dir: Path
    epochs: int = 1
    steps: int | None = None  # total optimizer steps; overrides epochs when set
    batch_size: int = 4  # per process (per GPU under torchrun)
    lr: float = 5e-5
    weight_decay: float = 0.01
    poly_power: float = 0.9
    min_lr: float = 0.0
    max_grad_norm: float | None = None
    workers: int = 0
    seed: int = 0
    log_interval: int = 10
    checkpoint_every: int | None = 500  # steps; a final checkpoint is always written
    resume: bool = False
    progress: bool = True
    device: str | None = None  # default: this rank's GPU if any, else CPU
    drop_last: bool = True

    def to_json(self) -> dict:
        d = dataclasses.asdict(self)
        d["out_dir"] = str(self.out_dir)
        return d


@dataclass
class TrainResult:
    step: int
    epoch: int
    losses: list[tuple[int, float]] = field(default_factory=list)  # (step, loss) of this run, rank 0's view
    checkpoint: Path | None = None
    world_size: int = 1
    seconds: float = 0.0
    steps_per_epoch: int = 0

    @property
    def epochs_done(self) -> float:
        return self.step / self.steps_per_epoch if self.steps_per_epoch else 0.0

    @property
    def final_loss(self) -> float | None:
        return self.losses[-1][1] if self.losses else None


# --- distributed helpers -----------------------------------------------------------------


@dataclass(frozen=True)
class DistInfo:
    rank: int = 0
    world_size: int = 1
    local_rank: int = 0

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        return self.world_size > 1


def dist_info() -> DistInfo:
    """This process's place in a torchrun launch (rank 0 of 1 when not launched by torchrun)."""
    return DistInfo(int(os.environ.get("RANK", 0)), int(os.environ.get("WORLD_SIZE", 1)), int(os.environ.get("LOCAL_RANK", 0)))


def _setup_distributed(info: DistInfo, device_override: str | None):
    import torch
    import torch.distributed as dist

    if device_override:
        device = torch.device(device_override)
    elif torch.cuda.is_available():
        device = torch.device("cuda", info.local_rank if info.distributed else 0)
    else:
        device = torch.device("cpu")
    if device.type == "cuda":
        torch.cuda.set_device(device)
    if info.distributed and not dist.is_initialized():
        dist.init_process_group(backend="nccl" if device.type == "cuda" else "gloo")
    return device


def _to_device(batch: Any, device) -> Any:
    import torch

    if isinstance(batch, torch.Tensor):
        return batch.to(device, non_blocking=True)
    if isinstance(batch, dict):
        return {k: _to_device(v, device) for k, v in batch.items()}
    if isinstance(batch, (list, tuple)) and batch and any(isinstance(v, (torch.Tensor, dict, list, tuple)) for v in batch):
        return type(batch)(_to_device(v, device) for v in batch)
    return batch


class _SkipFirst:
    """A sampler that drops its first ``skip`` indices (the part of an epoch already trained on)."""

    def __init__(self, sampler, skip: int) -> None:
        self.sampler, self.skip = sampler, skip

    def __iter__(self) -> Iterator[int]:
        for i, index in enumerate(self.sampler):
            if i >= self.skip:
                yield index

    def __len__(self) -> int:
        return max(0, len(self.sampler) - self.skip)


def step_seed(seed: int, step: int, rank: int) -> int:
    return (seed * 1_000_003 + step * 7_919 + rank * 104_729) % (2**63 - 1)


def poly_factor(step: int, total: int, power: float) -> float:
    """(1 - step/total)^power, the polynomial decay LAVT and CROG use; 0 at the end."""
    return max(0.0, 1.0 - step / max(1, total)) ** power


# --- checkpoints ----------------------------------------------------------------------


def unwrap(model):
    return model.module if hasattr(model, "module") else model


def save_weights(model, path: str | Path, config: dict | None = None) -> None:
    """The model's weights as safetensors, with ``config`` as JSON metadata."""
    from safetensors.torch import save_model

    metadata = {CONFIG_METADATA_KEY: json.dumps(config)} if config is not None else None
    save_model(unwrap(model), str(path), metadata=metadata)


def load_weights(model, path: str | Path, strict: bool = True) -> dict | None:
    """Load safetensors weights into ``model``; returns the stored config (or None)."""
    from safetensors import safe_open
    from safetensors.torch import load_model

    path = Path(path)
    if not path.is_file():
        raise OgrgError(f"no weights file {path}; train first or pass the path of a .safetensors checkpoint")
    missing, unexpected = load_model(unwrap(model), str(path), strict=strict)
    with safe_open(str(path), framework="pt") as f:
        meta = f.metadata() or {}
    return json.loads(meta[CONFIG_METADATA_KEY]) if CONFIG_METADATA_KEY in meta else None


def checkpoint_dir(out_dir: str | Path) -> Path:
    return Path(out_dir) / CHECKPOINT_DIR


def _save_checkpoint(out_dir: Path, model, optimizer, scheduler, step: int, epoch: int, loss: float | None,
                     cfg: TrainConfig, model_config: dict | None) -> Path:
    import torch

    final = checkpoint_dir(out_dir)
    tmp = final.with_name(final.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    save_weights(model, tmp / WEIGHTS_FILE, model_config)
    torch.save({
        "optimizer": optimizer.state_dict(),
        "scheduler": scheduler.state_dict(),
        "step": step,
        "epoch": epoch,
    }, tmp / STATE_FILE)
    (tmp / STATE_JSON).write_text(json.dumps({"step": step, "epoch": epoch, "loss": loss, "config": cfg.to_json(),
                                              "model_config": model_config}, indent=2))
    old = final.with_name(final.name + ".old")
    shutil.rmtree(old, ignore_errors=True)
    if final.exists():
        final.rename(old)
    tmp.rename(final)
    shutil.rmtree(old, ignore_errors=True)
    return final


def _load_checkpoint(out_dir: Path, model, optimizer, scheduler, device) -> tuple[int, int]:
    import torch

    ckpt = checkpoint_dir(out_dir)
    if not (ckpt / STATE_FILE).is_file():
        return 0, 0
    load_weights(model, ckpt / WEIGHTS_FILE)
    state = torch.load(ckpt / STATE_FILE, map_location="cpu", weights_only=True)
    optimizer.load_state_dict(state["optimizer"])
    scheduler.load_state_dict(state["scheduler"])
    return int(state["step"]), int(state["epoch"])


# --- the loop ------------------------------------------------------------------------------


def train(
    model,
    loss_fn: Callable[[Any, Any], Any],
    dataset,
    cfg: TrainConfig,
    *,
    collate_fn: Callable | None = None,
    model_config: dict | None = None,
    on_log: Callable[[int, float, float], None] | None = None,
) -> TrainResult:
    """Train ``model`` on ``dataset`` by minimising ``loss_fn(model, batch)`` (a scalar tensor).

    Batches come from a DataLoader over ``dataset`` with ``collate_fn`` and are moved to the
    device (tensors, recursively through dicts/lists) before ``loss_fn`` sees them. Under
    torchrun the model is wrapped in DistributedDataParallel: ``loss_fn`` must call the
    model it is given (the wrapper), so gradients are averaged across processes.
    """
    import torch
    from torch.utils.data import DataLoader, DistributedSampler

    info = dist_info()
    device = _setup_distributed(info, cfg.device)
    out_dir = Path(cfg.out_dir)
    if info.is_main:
        out_dir.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(cfg.seed)

    model = model.to(device)
    if len(dataset) == 0:
        raise OgrgError("the training set is empty; check the data path and split")
    sampler: DistributedSampler[Any] = DistributedSampler(dataset, num_replicas=info.world_size, rank=info.rank,
                                                          shuffle=True, seed=cfg.seed, drop_last=False)
    per_epoch = len(sampler) // cfg.batch_size if cfg.drop_last else math.ceil(len(sampler) / cfg.batch_size)
    if per_epoch == 0:
        raise OgrgError(f"{len(dataset)} samples over {info.world_size} process(es) make no full batch of "
                        f"{cfg.batch_size}; lower --batch-size")
    total = int(cfg.steps) if cfg.steps else int(cfg.epochs) * per_epoch

    params = [p for p in model.parameters() if p.requires_grad]
    optimizer = torch.optim.AdamW(params, lr=cfg.lr, weight_decay=cfg.weight_decay)
    floor = cfg.min_lr / cfg.lr if cfg.lr > 0 else 0.0
    scheduler = torch.optim.lr_scheduler.LambdaLR(
        optimizer, lambda s: floor + (1 - floor) * poly_factor(s, total, cfg.poly_power))

    step, epoch = 0, 0
    if cfg.resume:
        step, epoch = _load_checkpoint(out_dir, model, optimizer, scheduler, device)
    if info.distributed:
        from torch.nn.parallel import DistributedDataParallel

        ddp_model = DistributedDataParallel(model, device_ids=[device.index] if device.type == "cuda" else None)
    else:
        ddp_model = model

    losses: list[tuple[int, float]] = []
    result = TrainResult(step=step, epoch=epoch, losses=losses, world_size=info.world_size, steps_per_epoch=per_epoch)
    start = time.monotonic()
    bar = None
    if cfg.progress and info.is_main:
        from tqdm import tqdm

        bar = tqdm(total=total, initial=step, desc="train", dynamic_ncols=True)
    log_file = (out_dir / LOG_FILE).open("a") if info.is_main else None
    last_loss: float | None = None
    try:
        while step < total:
            epoch = step // per_epoch
            sampler.set_epoch(epoch)
            skip = (step - epoch * per_epoch) * cfg.batch_size
            loader = DataLoader(dataset, batch_size=cfg.batch_size, sampler=_SkipFirst(sampler, skip),
                                num_workers=cfg.workers, collate_fn=collate_fn, drop_last=cfg.drop_last,
                                pin_memory=device.type == "cuda", persistent_workers=False)
            ddp_model.train()
            for batch in loader:
                if step >= total:
                    break
                batch = _to_device(batch, device)
                # Random ops in the step (dropout, ...) draw from a stream fixed by (seed, step, rank),
                # so a resumed run repeats exactly what an uninterrupted one would have done.
                torch.manual_seed(step_seed(cfg.seed, step, info.rank))
                loss = loss_fn(ddp_model, batch)
                if not torch.isfinite(loss):
                    raise OgrgError(f"the loss became {loss.item()} at step {step + 1}; lower the learning rate "
                                    f"(--lr) or check the data")
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                if cfg.max_grad_norm:
                    torch.nn.utils.clip_grad_norm_(params, cfg.max_grad_norm)
                optimizer.step()
                scheduler.step()
                step += 1
                value = loss.detach()
                if info.distributed:
                    import torch.distributed as dist

                    dist.all_reduce(value, op=dist.ReduceOp.SUM)
                    value = value / info.world_size
                last_loss = float(value)
                losses.append((step, last_loss))
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix(loss=f"{last_loss:.4f}", lr=f"{scheduler.get_last_lr()[0]:.2e}", epoch=epoch)
                if log_file is not None and (step % max(1, cfg.log_interval) == 0 or step == total):
                    lr_now = scheduler.get_last_lr()[0]
                    log_file.write(json.dumps({"step": step, "epoch": epoch, "loss": last_loss, "lr": lr_now}) + "\n")
                    log_file.flush()
                    if on_log is not None:
                        on_log(step, last_loss, float(lr_now))
                if cfg.checkpoint_every and step % cfg.checkpoint_every == 0 and step < total and info.is_main:
                    result.checkpoint = _save_checkpoint(out_dir, model, optimizer, scheduler, step,
                                                         step // per_epoch, last_loss, cfg, model_config)
        epoch = step // per_epoch
        if info.is_main:
            result.checkpoint = _save_checkpoint(out_dir, model, optimizer, scheduler, step, epoch, last_loss,
                                                 cfg, model_config)
        if info.distributed:
            import torch.distributed as dist

            dist.barrier()
    finally:
        if bar is not None:
            bar.close()
        if log_file is not None:
            log_file.close()
    result.step, result.epoch, result.seconds = step, epoch, time.monotonic() - start
    return result


def shutdown_distributed() -> None:
    """Tear the process group down at the end of a torchrun job (a no-op otherwise)."""
    import torch.distributed as dist

    if dist.is_available() and dist.is_initialized():
        dist.destroy_process_group()
