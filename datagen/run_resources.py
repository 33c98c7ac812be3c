"""What datagen supplies to the workflow engine: its dataset readers, as a per-process resource.

The engine (:mod:`workflows`) knows no dataset; a run's
:class:`~workflows.context.RunContext` carries :data:`RESOURCES`, and a stage
gets a sequence's reader with :func:`sequence_reader`. The reader is opened
once per worker process and opened again when the files it was opened from
(poses, calibration, image folders) changed since.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence, Union

from datagen.readers import SequenceReader, open_sequence
from workflows import Resource, RunContext

READER = "reader"


def open_reader(context: RunContext, sequence: str) -> SequenceReader:
    """Open one sequence of the run's dataset with the run's ``data`` section."""
    return open_sequence(Path(context.dataset), str(sequence), context.config.data)


def reader_files(reader: SequenceReader) -> Sequence[Path]:
    """The files a reader was opened from (the engine reopens it when their size or mtime changed)."""
    return reader.opened_from


RESOURCES = {READER: Resource(open_reader, reader_files, ("data",))}


def sequence_reader(context: RunContext, sequence: str) -> SequenceReader:
    """The sequence's reader in this process (opened on first use)."""
    return context.resource(READER, sequence)


def run_context(
    dataset: Union[str, Path], sequences: Sequence[str], config: Any, out_dir: Union[str, Path], device: str = "cpu"
) -> RunContext:
    """A run context for datagen's pipelines: the engine's context with datagen's readers."""
    return RunContext(Path(dataset), tuple(sequences), config, Path(out_dir), device, RESOURCES)
