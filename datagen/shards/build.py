"""The shard build: plan the shards, run one engine task per shard, write the manifest last.

:func:`plan_build` (:mod:`datagen.shards.plan`) checks the inputs and cuts
the samples into shards; :func:`run_plan` runs the plan on the workflow
engine (:func:`workflows.run_stages` with :mod:`datagen.shards.pipeline`'s
stage): in this process (``--workers 0``) or on dask, with the engine's
retries, failure collection, cache and progress. Each task writes exactly
one shard file (or keeps a valid one) and caches its manifest records.

Resuming is per shard: a shard whose inputs, plan and file are unchanged
since the last run is not even opened; one that changed is checked and kept
when it is still valid for the plan (:mod:`datagen.shards.shard_task`), and
written again otherwise. The manifest is removed when a build starts and
written when every shard is in place, so a folder with a manifest is always
complete. A build holds a lock on its folder (``OUT/.lock``), and the
shared lock of the mask folder while it reads it (:func:`datagen.shards.masks.reading_masks`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence, TextIO

from base import remove_temp_files, to_plain
from datagen.config import PipelineConfig
from datagen.out.names import INDEX_MASK_FILE, index_mask_path
from datagen.run_resources import run_context
from datagen.shards.layout import ShardLayout
from datagen.shards.manifest import SampleRecord, build_manifest, write_manifest
from datagen.shards.masks import reading_masks
from datagen.shards.pipeline import STAGE, shard_specs, unit_plan
from datagen.shards.plan import BuildPlan, ShardBuild, plan_build
from datagen.shards.shard_task import ShardResult, load_result
from monorec import shard_format as contract
from workflows import ClusterOptions, Outcome, RunOptions, RunReport, folder_lock, run_stages


class ShardBuildError(RuntimeError):
    """Some shards could not be built; the others are on disk for the next run.

    Attributes:
        failures: ``(shard file, what went wrong)`` of every shard not in place, in shard order.
        total: shards planned.
        report: the run's report (tracebacks in ``OUT/run-report.json``).
    """

    def __init__(self, failures: Sequence[tuple[str, str]], total: int, report: RunReport):
        self.failures = list(failures)
        self.total = total
        self.report = report
        listed = "; ".join(f"{file}: {why}" for file, why in self.failures)
        super().__init__(f"{len(self.failures)} of {total} shards failed ({listed}); rerun to resume")


@dataclass(frozen=True)
class BuildSummary:
    """What a build produced (for the CLI and the demo)."""

    out: Path
    manifest: Path
    shards: int
    samples: int
    moving_samples: int
    rebuilt: tuple[str, ...]
    reused: tuple[str, ...]
    bytes: int
    seconds: float
    layout: ShardLayout
    target_note: str


def build_shards(
    dataset: Path,
    sequences: Sequence[str],
    config: PipelineConfig,
    out: Path,
    masks: Optional[Path],
    cluster: ClusterOptions = ClusterOptions(workers=0),
    stream: Optional[TextIO] = None,
) -> BuildSummary:
    """Build (or resume) the shards of ``sequences`` into ``out`` and write the manifest.

    Args:
        dataset: dataset root (KITTI or custom layout, ``config.data.layout``).
        sequences: sequence names.
        config: the pipeline config (``data``, ``shards`` and ``workflow`` used; all recorded).
        out: shard folder (created).
        masks: mask folder in the official layout, or None to build without masks.
        cluster: where the tasks run (default: in this process).
        stream: where the engine reports progress (stderr by default).

    Raises:
        DatasetError: bad input, or masks their folder's record does not vouch for (nothing written).
        datagen.out.lock.OutputFolderBusy: a build-masks is writing into ``masks``.
        ShardBuildError: some shards failed (the others stay for a resume).
        OSError: the folder, its lock, the run report or the manifest cannot be written.
    """
    start = time.monotonic()
    with reading_masks(masks):  # no build-masks writes into the masks from the plan to the manifest
        plan = plan_build(dataset, sequences, config, out, masks)
        return run_plan(plan, cluster, stream=stream, start=start)


def run_plan(
    plan: BuildPlan,
    cluster: ClusterOptions = ClusterOptions(workers=0),
    *,
    force: bool = False,
    fail_fast: bool = False,
    stream: Optional[TextIO] = None,
    start: Optional[float] = None,
    progress: bool = True,
) -> BuildSummary:
    """Run a checked :func:`plan_build` (the CLI plans before it starts a cluster).

    Args:
        plan: from :func:`plan_build`.
        cluster: where the tasks run.
        force: rewrite every shard, valid or not (``--force shards``).
        fail_fast: stop at the first shard that still fails after its retries.
        stream: where the engine reports progress (stderr by default).
        start: ``time.monotonic()`` the build's clock starts from.
        progress: draw the engine's progress bars.

    Raises:
        ShardBuildError: some shards failed after their retries.
        workflows.errors.WorkDirBusy: another build holds the folder or the work folder.
        OSError: the folder, its lock, the run report or the manifest cannot be written.
    """
    start = time.monotonic() if start is None else start
    config, out = plan.config, plan.out
    out.mkdir(parents=True, exist_ok=True)
    with folder_lock(out):  # one build per shard folder, whatever its work folder
        previous = _previous_hashes(out)
        _clean(out, {t.file for t in plan.tasks})
        build = plan.build(force, previous)
        work_dir = config.workflow.work_dir
        options = RunOptions(
            work_dir=Path(work_dir) if work_dir is not None else None,
            retries=config.workflow.retries,
            fail_fast=fail_fast,
            force=(STAGE,) if force else (),
            progress=progress,
        )
        context = run_context(plan.dataset, build.sequences, build, out)
        report = run_stages(shard_specs(), unit_plan(build), context, cluster, options, stream)
        ordered, rebuilt = _results(build, report)
        samples = [r for res in ordered for r in res.samples]
        manifest = build_manifest(
            config=to_plain(config),
            dataset=plan.dataset,
            layout_name=config.data.layout,
            sequences=_sequence_entries(plan, samples),
            masks=plan.masks,
            layout=plan.layout,
            shards=[res.shard for res in ordered],
            samples=samples,
        )
        manifest_path = write_manifest(out, manifest)
    return BuildSummary(
        out=out,
        manifest=manifest_path,
        shards=len(ordered),
        samples=len(samples),
        moving_samples=sum(r.moving_pixels > 0 for r in samples),
        rebuilt=tuple(res.shard.file for res in ordered if res.shard.file in rebuilt),
        reused=tuple(res.shard.file for res in ordered if res.shard.file not in rebuilt),
        bytes=sum(res.shard.bytes for res in ordered),
        seconds=time.monotonic() - start,
        layout=plan.layout,
        target_note=manifest["targets"]["note"],
    )


def _results(build: ShardBuild, report: RunReport) -> tuple[list[ShardResult], set[str]]:
    """Every shard's records in shard order, and the files this run wrote; raises when some shard is missing."""
    outcomes = {o.id.frame: o for o in report.outcomes if o.id.stage == STAGE}
    results: list[ShardResult] = []
    rebuilt: set[str] = set()
    failures: list[tuple[str, str]] = []
    for task in build.tasks:
        o = outcomes.get(task.index)
        if o is None or not o.ok or o.path is None:
            failures.append((task.file, _why(o)))
            continue
        result = load_result(Path(o.path))
        results.append(result)
        if o.computed and result.rebuilt:
            rebuilt.add(task.file)
    if failures:
        raise ShardBuildError(failures, len(build.tasks), report)
    return results, rebuilt


def _why(outcome: Optional[Outcome]) -> str:
    if outcome is None or outcome.cancelled:
        return "not run: the build stopped at the first failure (--fail-fast)"
    return outcome.problem or outcome.status


def _sequence_entries(plan: BuildPlan, records: Sequence[SampleRecord]) -> list[dict]:
    entries = []
    ids = contract.sequence_ids([r.name for r in plan.readers])
    for reader, seq_id in zip(plan.readers, ids):
        mine = [r for r in records if r.sequence == reader.name]
        flags = None
        if plan.masks is not None:
            flags = INDEX_MASK_FILE if index_mask_path(plan.masks, reader.name).is_file() else "mask non-empty"
        entries.append(
            {
                "name": reader.name,
                "id": seq_id,
                "frames": len(reader.frame_ids),
                "samples": len(mine),
                "moving_samples": sum(r.moving_pixels > 0 for r in mine),
                "stereo": reader.is_stereo,
                "moving_flag_source": flags,
            }
        )
    return entries


def _previous_hashes(out: Path) -> dict[str, tuple[str, str]]:
    """``file -> (key, sha256)`` from an existing manifest (empty when there is none or it is unreadable)."""
    try:
        manifest = contract.load_manifest(out / contract.MANIFEST_NAME)
        return {s["file"]: (s.get("key", ""), s["sha256"]) for s in manifest["shards"]}
    except (OSError, ValueError, KeyError, TypeError):
        return {}


def _clean(out: Path, planned: set[str]) -> None:
    """Remove the manifest, temp files of interrupted runs and shards the plan no longer has."""
    (out / contract.MANIFEST_NAME).unlink(missing_ok=True)
    remove_temp_files(out)
    for shard in out.glob(contract.SHARD_GLOB):
        if shard.name not in planned:
            shard.unlink()
