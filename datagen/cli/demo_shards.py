"""The shard step of ``datagen demo``: build shards, verify them, read a batch back."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

from datagen.config import PipelineConfig
from datagen.errors import DatasetError
from datagen.shards import build_shards, plan_build, verify_shards
from datagen.shards.masks import check_masks_exist

DEMO_BATCH = 4  # samples read back through ShardDataset


def masks_if_complete(dataset: Path, sequence: str, cfg: PipelineConfig, masks: Path) -> Optional[Path]:
    """``masks`` when it holds a mask for every sample, else None (build as with ``--no-masks``)."""
    samples = plan_build(dataset, [sequence], cfg, masks, None).samples
    try:
        check_masks_exist(masks, ((s.sequence, s.frame_id) for s in samples))
    except DatasetError:
        return None
    return masks


def run_step(step: int, dataset: Path, out: Path, cfg: PipelineConfig, sequence: str, masks: Path) -> Path:
    """Print one demo block: shards under ``out/shards``, their verification, one batch's shapes; returns the folder."""
    import torch
    from torch.utils.data import DataLoader

    from monorec import ShardDataset

    use = masks_if_complete(dataset, sequence, cfg, masks)
    print(f"[{step}] shards" + ("" if use else f" (no masks in {masks} yet: built as with --no-masks)"))
    summary = build_shards(dataset, [sequence], cfg, out / "shards", use)
    print(
        f"    {summary.samples} samples in {summary.shards} shard(s), "
        f"{summary.bytes / summary.samples / 1e6:.2f} MB per sample, {summary.seconds:.1f} s: {summary.out}"
    )
    report = verify_shards(summary.out)
    print(f"    verify: {'ok' if report.ok else 'FAILED'} ({report.shards} shards, {report.samples} samples)")
    dataset_ = ShardDataset(summary.out, return_mvobj_mask=use is not None)
    sample, target = next(iter(DataLoader(dataset_, batch_size=min(DEMO_BATCH, len(dataset_)), shuffle=False)))
    shapes = ", ".join(f"{k} {tuple(v.shape)}" for k, v in sample.items() if isinstance(v, torch.Tensor))
    print(
        f"    batch: {shapes}; {len(sample['frames'])} frames; target {tuple(target.shape)}, "
        f"{float((target > 0).float().mean()):.1%} pixels with depth"
    )
    return summary.out
