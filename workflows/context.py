"""The context every stage's ``compute`` receives: small, picklable, rebuilt lazily.

A :class:`RunContext` holds only plain values (paths, sequence names, the
frozen config object, the device) and the descriptions of the per-process
resources the pipeline supplies (:class:`Resource`). It travels to each
worker once (the dask executor submits it as one shared task that every
stage task depends on); anything heavy it hands out (dataset readers,
models) is built on first use inside the process that needs it and cached
there by :mod:`workflows.worker_state`.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Hashable, Iterable, Iterator, Mapping, Optional, Union

from base import atomic_path, config_hash
from workflows import worker_state
from workflows.cache import stage_digest
from workflows.fingerprint import files_fingerprint


@dataclass(frozen=True)
class Resource:
    """A per-process object that stages ask the context for by name (e.g. a dataset reader).

    Attributes:
        open: ``open(context, *key) -> object``; a module-level function (or
            a ``functools.partial`` of one), since it travels to workers by
            reference.
        source_files: optional ``source_files(object) -> paths`` of the
            files the object was opened from. A worker process outlives runs
            (an existing cluster serves many commands), so a kept object
            whose files changed since it was opened (their size or
            modification time, :func:`workflows.fingerprint.files_fingerprint`)
            is opened again.
        config_sections: config sections the object depends on (dotted
            paths, as ``StageSpec.config_sections``); another value opens
            another object.
    """

    open: Callable[..., Any]
    source_files: Optional[Callable[[Any], Iterable[Union[str, Path]]]] = None
    config_sections: tuple[str, ...] = ()

    def state(self, obj: Any) -> Optional[str]:
        """The fingerprint of the files ``obj`` was opened from (None without ``source_files``)."""
        return files_fingerprint(self.source_files(obj)) if self.source_files is not None else None


@dataclass(frozen=True)
class RunContext:
    """What a stage may use besides its inputs.

    Attributes:
        dataset: dataset root (must be visible to every worker).
        sequences: the sequence names of the run.
        config: the run's frozen config object.
        out_dir: the run's output folder (visible to every worker).
        device: ``"cpu"`` or ``"cuda"`` (a GPU worker sees one device, so
            ``"cuda"`` means that one).
        resources: name -> :class:`Resource` the pipeline supplies
            (:meth:`resource` opens them).
    """

    dataset: Path
    sequences: tuple[str, ...]
    config: Any
    out_dir: Path
    device: str = "cpu"
    resources: Mapping[str, Resource] = field(default_factory=dict)

    @property
    def dataset_id(self) -> str:
        """Identifies the source data in cache keys."""
        return str(Path(self.dataset).resolve())

    def resource(self, name: str, *key: Hashable) -> Any:
        """The resource ``name`` for ``key`` (e.g. a sequence name), opened once per process.

        Raises:
            KeyError: the pipeline supplied no resource of that name.
        """
        try:
            spec = self.resources[name]
        except KeyError:
            raise KeyError(
                f"no resource {name!r} in this run (known: {', '.join(sorted(self.resources)) or 'none'})"
            ) from None
        digest = stage_digest(self.config, spec.config_sections)
        cache_key = ("resource", name, self.dataset_id, tuple(map(str, key)), digest)

        def open_it() -> tuple[Any, Optional[str]]:
            obj = spec.open(self, *key)
            return obj, spec.state(obj)

        obj, state = worker_state.get_or_create(cache_key, open_it)
        if spec.source_files is not None and spec.state(obj) != state:
            worker_state.forget(cache_key)
            obj, state = worker_state.get_or_create(cache_key, open_it)
        return obj

    def model(self, name: str, factory: Callable[[], Any], *key_parts: Any) -> Any:
        """A model (or any heavy object) built once per process.

        Args:
            name: what it is, e.g. ``"maskrcnn"``.
            factory: builds it; called only in the process that needs it.
            key_parts: what else distinguishes it, typically the config
                section it is built from (hashed, so any frozen config works).
        """
        cache_key: Hashable = ("model", name, self.device, config_hash(list(key_parts)))
        return worker_state.get_or_create(cache_key, factory)

    @contextlib.contextmanager
    def atomic_output(self, path: Union[str, Path]) -> Iterator[Path]:
        """Yield a temporary path that becomes ``path`` only if the block succeeds.

        ``path`` is relative to ``out_dir`` unless absolute; its folders are created.
        """
        final = Path(path)
        if not final.is_absolute():
            final = Path(self.out_dir) / final
        with atomic_path(final) as tmp:
            yield tmp
