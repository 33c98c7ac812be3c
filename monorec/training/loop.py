"""The training loop: epochs of steps, validation, the best checkpoint, exact resume.

Determinism: the batches of an epoch are a function of (seed, epoch)
(:mod:`monorec.training.sampling`), DataLoaders draw their worker seeds from
their own generators, and checkpoints keep every global generator's state, so
an interrupted and resumed run on the CPU gives the same losses as an
uninterrupted one. Shard datasets are read by
:class:`monorec.shard_loader.ShardLoader`, which draws each sample's colour
jitter from (the epoch's generator, the sample's index): exact on resume with
any ``data.num_workers``. NOTE: another dataset goes through a DataLoader,
whose jitter is drawn inside its workers and is exact only when resuming at
an epoch boundary.

Several processes (:mod:`monorec.training.distributed`): each rank trains
on its share of every global batch (:func:`monorec.training.sampling.rank_batches`)
through DDP, with per-step seeds from (seed, epoch, step, rank); the step's
values and validation sums are reduced over the ranks, so every rank holds
the same record; rank 0 alone writes checkpoints and logs.

Batches travel as uint8 images (``ShardDataset(images="uint8")``: 4x fewer
bytes from the workers and to the device) and become the network's float
images on the device (:func:`monorec.data.to_network`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional

import torch
from torch.utils.data import DataLoader, Dataset

from monorec.metrics import depth_metrics, mask_metrics
from monorec.network_input import to_network
from monorec.shard_loader import ShardLoader, can_read_in_place
from monorec.training import checkpointing, distributed
from monorec.training.config import LossConfig, TrainDataConfig, TrainerConfig
from monorec.training.distributed import RankInfo
from monorec.training.logs import RunLogs
from monorec.training.progress import EpochProgress
from monorec.training.sampling import epoch_batches, loader_seed, rank_batches, validation_batches
from monorec.training.stages import TrainingStage

BEST_NAME = "model_best.pth"
EPOCH_NAME = "checkpoint-epoch{epoch}.pth"  # the official trainer's names
STEP_NAME = "checkpoint-step{step}.pth"  # where a capped (max_steps) run stops mid-epoch


def to_device(value, device: torch.device):
    """A batch (dicts, lists, tensors) on ``device``."""
    if isinstance(value, dict):
        return {k: to_device(v, device) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(to_device(v, device) for v in value)
    return value.to(device, non_blocking=True) if isinstance(value, torch.Tensor) else value


def _naming_the_limit(loader: ShardLoader):
    """The loader's batches; its timeout error also names the config key that sets the limit."""
    try:
        yield from loader
    except TimeoutError as exc:
        raise TimeoutError(f"{exc} (the limit is data.loader_timeout_s)") from None


class Means:
    """Running means of named per-batch values; NaN batches are left out (official)."""

    def __init__(self, state: Optional[dict] = None):
        self.sums: dict[str, float] = dict(state["sums"]) if state else {}
        self.counts: dict[str, int] = dict(state["counts"]) if state else {}

    def add(self, values: dict[str, float]) -> None:
        """Add one batch's values; NaN values are skipped."""
        for k, v in values.items():
            if not math.isnan(v):
                self.sums[k] = self.sums.get(k, 0.0) + v
                self.counts[k] = self.counts.get(k, 0) + 1

    def means(self, prefix: str) -> dict[str, float]:
        """The means so far, keys prefixed with ``prefix``."""
        return {f"{prefix}{k}": self.sums[k] / self.counts[k] for k in self.sums}

    def state(self) -> dict:
        """The sums and counts, for a checkpoint (``Means(state)`` restores them)."""
        return {"sums": dict(self.sums), "counts": dict(self.counts)}


@dataclass
class TrainState:
    """Where a run is: completed epochs, steps, steps into the current epoch."""

    epoch: int = 0
    step: int = 0
    batch_in_epoch: int = 0
    monitor_best: float = math.inf
    epoch_totals: Optional[dict] = None


@dataclass
class TrainResult:
    """What a run produced."""

    out: Path
    best: Optional[Path]
    last: Optional[Path]
    state: TrainState
    epochs: list[dict] = field(default_factory=list)


@dataclass
class Trainer:
    """Runs the epochs of one stage (built by :func:`monorec.training.run.train`)."""

    model: torch.nn.Module
    spec: TrainingStage
    weights: LossConfig
    moving_pixel_ratio: Optional[float]
    optimizer: torch.optim.Optimizer
    scheduler: torch.optim.lr_scheduler.LRScheduler
    scaler: torch.amp.GradScaler
    train_set: Dataset
    val_set: Optional[Dataset]
    data: TrainDataConfig
    trainer: TrainerConfig
    seed: int
    device: torch.device
    out: Path
    config: dict
    frozen: tuple[str, ...]
    logs: RunLogs
    state: TrainState
    log: Callable[[str], None] = print
    ranks: RankInfo = field(default_factory=RankInfo)
    network: Optional[torch.nn.Module] = None  # the forward passes in DDP (several ranks); None = ``model``
    result: TrainResult = field(init=False)

    def run(self) -> TrainResult:
        """Train epochs until ``trainer.epochs`` or ``trainer.max_steps`` is reached.

        Returns:
            The run's output folder, best and last checkpoints and final state.
        """
        self.result = TrainResult(self.out, None, None, self.state)
        best = self.out / BEST_NAME
        self.result.best = best if best.is_file() else None
        if self._capped():
            self.log(f"already at trainer.max_steps ({self.state.step} steps): nothing to train")
        while self.state.epoch < self.trainer.epochs and not self._capped():
            if not self._epoch(self.state.epoch + 1):
                break
        self.logs.close()
        if self.ranks.distributed:
            distributed.wait_for_all(self.device)
        return self.result

    # ---------------------------------------------------------------- steps

    def _capped(self) -> bool:
        return self.trainer.max_steps is not None and self.state.step >= self.trainer.max_steps

    def _train_mode(self) -> None:
        self.model.train()
        for name in self.frozen:  # frozen modules stay deterministic (MaskModule dropout)
            getattr(self.model, f"{checkpointing.OFFICIAL_MODULE[name]}_module").eval()

    def _forward(self, sample: dict, target: torch.Tensor, train: bool = False) -> tuple[dict, dict]:
        amp = self.scaler.is_enabled()
        with torch.autocast(self.device.type, dtype=torch.float16, enabled=amp):
            # Training steps of several ranks go through DDP, whose forward readies the gradients' reduction.
            pred = self.network(sample) if train and self.network is not None else self.spec.predict(self.model, sample)
        terms = self.spec.loss(pred, sample, target, self.weights, self.moving_pixel_ratio)
        return pred, terms

    def _metrics(self, pred: dict, sample: dict, target: torch.Tensor, terms: dict) -> dict[str, float]:
        values = {k: float(v.detach()) for k, v in terms.items()}
        if "inverse_depths" in pred:
            values.update(depth_metrics(pred["inverse_depths"][0].detach().float(), target, inverse=True))
        if "mask" in pred and "mvobj_mask" in sample:
            values.update(mask_metrics(pred["mask"].detach().float(), pred.get("aux_mask", sample["mvobj_mask"])))
        return values

    def _loader(self, dataset: Dataset, epoch: int, **kwargs):
        # Worker and jitter seeds come from this generator, never from the global one.
        generator = torch.Generator().manual_seed(loader_seed(self.seed, epoch))
        timeout = self.data.loader_timeout_s if self.data.num_workers else 0  # DataLoader: only with workers
        if can_read_in_place(dataset):
            return _naming_the_limit(
                ShardLoader(dataset, num_workers=self.data.num_workers, generator=generator, timeout=timeout, **kwargs)
            )
        return DataLoader(
            dataset,
            num_workers=self.data.num_workers,
            generator=generator,
            pin_memory=self.device.type == "cuda",
            timeout=timeout,
            **kwargs,
        )

    def _epoch(self, epoch: int) -> bool:
        """Train (the rest of) one epoch; False if it stopped at ``max_steps`` before its end."""
        batches = rank_batches(
            epoch_batches(len(self.train_set), self.data.batch_size, self.trainer.steps_per_epoch, self.seed, epoch),
            self.ranks.rank,
            self.ranks.world_size,
        )
        start = self.state.batch_in_epoch
        totals = Means(self.state.epoch_totals if start else None)
        progress = EpochProgress(
            f"epoch {epoch}/{self.trainer.epochs}",
            len(batches),
            done=start,
            enabled=self.trainer.progress and self.ranks.main,
        )
        lr = self.optimizer.param_groups[0]["lr"]
        started = time.monotonic()
        samples = 0
        self._train_mode()
        for sample, target in self._loader(self.train_set, epoch, batch_sampler=batches[start:]):
            sample, target = to_network(to_device(sample, self.device)), to_device(target, self.device)
            self.optimizer.zero_grad(set_to_none=True)
            if self.ranks.distributed:
                distributed.seed_step(self.seed, epoch, self.state.step, self.ranks.rank, self.device)
            pred, terms = self._forward(sample, target, train=True)
            self.scaler.scale(terms["loss"]).backward()
            self.scaler.step(self.optimizer)
            self.scaler.update()
            values = self._metrics(pred, sample, target, terms)
            if self.ranks.distributed:  # the global batch's values: the mean of the ranks' equal shares
                values = distributed.mean_over_ranks(values, self.device)
            totals.add(values)
            n = target.shape[0] * self.ranks.world_size
            samples += n
            self.state.step += 1
            self.state.batch_in_epoch += 1
            progress.step(1, n, values["loss"])
            self.logs.step({"step": self.state.step, "epoch": epoch, "lr": lr, **{k: values[k] for k in terms}})
            if self._capped() and self.state.batch_in_epoch < len(batches):
                progress.close()
                self.state.epoch_totals = totals.state()
                self.result.last = self._save(self.out / STEP_NAME.format(step=self.state.step))
                self.log(f"stopped at step {self.state.step} (trainer.max_steps): {self.result.last}")
                return False
        progress.close()
        record = {
            "epoch": epoch,
            "step": self.state.step,
            "lr": lr,
            **totals.means("train_"),
            "seconds": time.monotonic() - started,
            "samples_per_s": samples / max(time.monotonic() - started, 1e-9),
        }
        if self.val_set is not None:
            record.update(self._validate(epoch))
        self._finish_epoch(epoch, record)
        return True

    # ----------------------------------------------------------- epoch ends

    def _validate(self, epoch: int) -> dict[str, float]:
        self.model.eval()
        if self.ranks.distributed:
            distributed.share_buffers(self.model)  # every rank validates the model rank 0 saves
        totals = Means()
        batches = validation_batches(
            len(self.val_set), self.data.val_batch_size, self.ranks.rank, self.ranks.world_size
        )
        with torch.no_grad():
            for sample, target in self._loader(self.val_set, epoch, batch_sampler=batches):
                sample, target = to_network(to_device(sample, self.device)), to_device(target, self.device)
                pred, terms = self._forward(sample, target)
                totals.add(self._metrics(pred, sample, target, terms))
        if self.ranks.distributed:
            sums, counts = distributed.sum_over_ranks(totals.sums, totals.counts, self.device)
            totals = Means({"sums": sums, "counts": counts})
        return totals.means("val_")

    def _improved(self, value: float) -> bool:
        if math.isnan(value):
            return False
        best = self.state.monitor_best
        return value <= best if self.trainer.monitor_mode == "min" else value >= best

    def _finish_epoch(self, epoch: int, record: dict) -> None:
        key = f"{'val' if self.val_set is not None else 'train'}_{self.trainer.monitor}"
        value = record.get(key, math.nan)
        best = self._improved(value)
        if best:
            self.state.monitor_best = value
        record["best"] = int(best)
        self.state.epoch, self.state.batch_in_epoch, self.state.epoch_totals = epoch, 0, None
        self.scheduler.step()
        last_epoch = epoch == self.trainer.epochs or self._capped()
        written = None
        if epoch % self.trainer.save_period == 0 or last_epoch:
            written = self.result.last = self._save(self.out / EPOCH_NAME.format(epoch=epoch))
        if best:
            self.result.best = self._save_best(written)
        self.logs.epoch(record)
        self.result.epochs.append(record)
        shown = ", ".join(f"{k} {v:.4g}" for k, v in record.items() if k in (key, "train_loss", "val_loss"))
        self.log(f"epoch {epoch}: {shown}{' (best)' if best else ''}")

    def _save_best(self, written: Optional[Path]) -> Path:
        """``model_best.pth``: a copy of the checkpoint just ``written``, else written now."""
        target = self.out / BEST_NAME
        if not written:
            return self._save(target)
        return checkpointing.copy(written, target) if self.ranks.main else target

    def _save(self, path: Path) -> Path:
        """Write a checkpoint at ``path`` (rank 0 alone: every rank holds the same model)."""
        if not self.ranks.main:
            return path
        extra = {
            "scheduler": self.scheduler.state_dict(),
            "step": self.state.step,
            "batch_in_epoch": self.state.batch_in_epoch,
            "epoch_totals": self.state.epoch_totals,
            "rng": checkpointing.rng_state(),
            "grad_scaler": self.scaler.state_dict(),
            "world_size": self.ranks.world_size,
        }
        return checkpointing.save(
            path,
            self.model,
            self.optimizer,
            epoch=self.state.epoch,
            monitor_best=self.state.monitor_best,
            config=self.config,
            extra=extra,
        )
