"""HDF5 training shards: plan, build (resumable, one task per shard), manifest, verify.

| module | what |
|---|---|
| ``samples`` | which keyframes are samples; one sample's arrays from the readers; checksums |
| ``masks`` | the official mask layout (``mvobj_mask/*.npy``, ``index_mask.json``) |
| ``layout`` | datasets, shapes, dtypes, chunks and filters of a shard |
| ``writer`` | one shard file, atomically (temp name, fsync, SHA-256, rename) |
| ``h5_write`` | creating an HDF5 file write-through, so a full disk is an error, not a crash |
| ``manifest`` | ``manifest.json``, written last |
| ``plan`` | check the inputs, decide the layout, cut the samples into keyed shards |
| ``shard_task`` | one shard: keep a valid file or write it; its manifest records |
| ``pipeline`` | the build as a workflow: one engine unit and task per shard |
| ``build`` | run the plan on the workflow engine (dask or in-process), then the manifest |
| ``verify`` | a shard folder against its manifest |

The reading side (names, schema version, ``ShardDataset``) is :mod:`monorec.data`.
"""

from datagen.shards.build import BuildSummary, ShardBuildError, build_shards, run_plan
from datagen.shards.plan import BuildPlan, plan_build
from datagen.shards.verify import VerifyReport, verify_shards

__all__ = [
    "BuildPlan",
    "BuildSummary",
    "ShardBuildError",
    "VerifyReport",
    "build_shards",
    "plan_build",
    "run_plan",
    "verify_shards",
]
