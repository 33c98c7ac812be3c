"""``build-shards`` as a workflow: one engine unit per shard, one stage that keeps or writes it.

The workflow engine (:mod:`workflows`) runs tasks per unit of a
:class:`~workflows.plan.RunPlan`. For shards the units are the plan's shard
indices, not frames:

| what | how |
|---|---|
| units | one plan "sequence" named :data:`UNITS` whose ids are the shard indices 0..K-1 |
| identity | each unit's shard key (``SequencePlan.identities``: samples, layout, config, inputs) |
| stage | :data:`STAGE` (per unit): keep the shard in OUT if valid, else write it (``shard_task``) |
| result | the shard's manifest records, cached as JSON in the work folder |
| source files | the samples' images, depth PNGs and masks, the poses and calibration, and the shard in OUT itself |
| context | the run's ``config`` is the ``ShardBuild``; readers come from :mod:`datagen.run_resources` |

The shard in OUT is one of the task's source files because the task reads it
(to keep it) and its result describes it: a shard damaged or replaced since
(another size or modification time) runs its task again. A *missing* shard
is a state that recurs (the run that first wrote the shard planned it with
the same key), so the identity of an absent shard carries a token of this
run: its task always runs.

Everything the spec references is a module-level function, so it travels to
dask workers by reference.
"""

from __future__ import annotations

import functools
import uuid
from pathlib import Path
from typing import Any, Mapping, Optional

from datagen.run_resources import sequence_reader
from datagen.shards.plan import ShardBuild, shard_inputs
from datagen.shards.shard_task import ShardResult, load_result, run_shard_task, save_result
from workflows import RunPlan, SequencePlan, StageSpec

UNITS = "shards"  # the plan's one "sequence": its ids are shard indices
STAGE = "shards"  # the one stage (``--force shards``)
STAGE_VERSION = "1"


def shard_specs() -> list[StageSpec]:
    """The one stage of a shard build."""
    return [
        StageSpec(
            STAGE,
            (),
            ("data", "shards"),
            compute_shard,
            save_result,
            load_result,
            suffix=".json",
            version=STAGE_VERSION,
            source_files=shard_source_files,
        )
    ]


def unit_plan(build: ShardBuild) -> RunPlan:
    """The engine's plan: one unit per shard, named by its shard key (absent shards: plus a run token)."""
    token = uuid.uuid4().hex
    ids = tuple(t.index for t in build.tasks)
    identities = {
        t.index: t.key if (build.out / t.file).is_file() else f"{t.key}|absent in this run {token}" for t in build.tasks
    }
    return RunPlan((SequencePlan(UNITS, ids, ids, identities),))


def compute_shard(ctx: Any, unit: str, index: Optional[int], inputs: Mapping) -> ShardResult:
    """Keep or write shard ``index`` of the run's :class:`ShardBuild` (``ctx.config``)."""
    build: ShardBuild = ctx.config
    return run_shard_task(build, build.tasks[index], functools.partial(sequence_reader, ctx))


def shard_source_files(ctx: Any, unit: str, index: int) -> list[Path]:
    """The files shard ``index``'s task reads: its inputs, the sequences' metadata and the shard itself."""
    build: ShardBuild = ctx.config
    task = build.tasks[index]
    files = [build.out / task.file]
    sequences = []
    for s in task.samples:
        reader = sequence_reader(ctx, s.sequence)
        files += shard_inputs(reader, s.frame_id, build.layout, build.masks)
        if s.sequence not in sequences:
            sequences.append(s.sequence)
            files += reader.source.metadata_files
    return files
