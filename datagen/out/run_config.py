"""The config of a ``build-masks`` run, recorded in its output folder (``OUT/run-config.yaml``).

``build-masks`` writes the whole resolved config (every section, defaults
included, after ``extends`` and ``--set``) at the end of each run, so that
later commands on OUT (``datagen pointcloud``, ``datagen report``) use
exactly the run's settings: the stage cache is found wherever
``workflow.work_dir`` put it, and cached stage results match their keys.
It loads back with the ordinary loader and hashes to the run's
``config_hash`` (``summary.json``'s ``info.config_hash``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

from base import config_hash, dump_yaml, write_text_atomic
from datagen.config import PipelineConfig, load_pipeline_config
from datagen.out.names import run_config_path

HEADER = "# The resolved config of the last build-masks run into this folder (written by build-masks).\n"


def record_config(out: Path, config: PipelineConfig) -> Path:
    """Write ``config`` as ``OUT/run-config.yaml`` (atomically)."""
    text = HEADER + f"# config_hash: {config_hash(config)}\n" + dump_yaml(config)
    return write_text_atomic(run_config_path(out), text)


def recorded_config(out: Path) -> Optional[PipelineConfig]:
    """The config recorded in ``out``, or None when there is none.

    Raises:
        base.config.ConfigError: the file does not load (the message names it).
    """
    path = run_config_path(out)
    return load_pipeline_config(path) if path.is_file() else None


def recorded_config_text(out: Path) -> Optional[str]:
    """The text of the config recorded in ``out`` (what the report shows), or None when there is none."""
    path = run_config_path(out)
    return path.read_text() if path.is_file() else None
