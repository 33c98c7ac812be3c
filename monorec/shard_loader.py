"""Batches of a :class:`~monorec.data.ShardDataset` through reusable shared memory: :class:`ShardLoader`.

A drop-in for ``torch.utils.data.DataLoader`` over shards: it yields the
batches ``DataLoader``'s default collate would give (same keys, dtypes,
shapes and values), but worker processes write each sample straight into a
preallocated shared-memory batch (:mod:`monorec.batch_slots`), converting the
images in place, instead of building per-sample tensors that are then
stacked into fresh shared memory. The DataLoader's copies and page faults
are gone; what remains is reading the shards (docs/shards.md: figures).

Batches are views of the loader's memory: a batch, or any view of it, that
the caller keeps stays valid (its memory is not reused while referenced);
holding many batches holds that many slots. NOTE: the slots are pageable
memory, not pinned: a ``non_blocking`` copy to CUDA from them returns only
once the source has been read, so a slot is never reused under a copy.

Colour jitter: each sample is read with torch's generator seeded from
``(base seed, sample index)``, so a sample's jitter depends neither on
``num_workers`` nor on the batch it falls in (a DataLoader's depends on
which worker reads it), and a run resumed in the middle of an epoch draws
the jitter the uninterrupted run drew. The base seed is drawn once per
iteration from ``generator`` (without one, from torch's global generator, as
a DataLoader's). NOTE: a sample that one iteration reads twice is jittered
alike both times.

Workers never outlive the process that started them: each arms
:func:`base.die_with_parent` as it starts (PDEATHSIG on Linux when the
loader's first iteration runs on the main thread, else a watchdog), so a
SIGKILLed trainer leaves no worker behind. With ``timeout``, a worker that
gives no batch in time (stuck, or stopped by SIGSTOP) is killed and named.
"""

from __future__ import annotations

import multiprocessing
import os
import pickle
import queue
import threading
import time
import traceback
import weakref
from typing import Any, Iterable, Iterator, Optional, Sequence

import numpy as np
import torch
import torch.multiprocessing  # noqa: F401  (registers the reductions that send storages to workers)
from torch.utils.data import BatchSampler, RandomSampler, SequentialSampler

from base import die_with_parent
from monorec.batch_slots import BatchSlot, SlotLayout

PREFETCH = 2  # batches in flight per worker
POLL_S = 1.0  # how often a wait for a worker checks that the workers are alive
JOIN_S = 5.0  # how long close() waits for a worker to exit before terminating it


def can_read_in_place(dataset: Any) -> bool:
    """Whether :class:`ShardLoader` can read ``dataset`` (a shard dataset without a transform)."""
    return callable(getattr(dataset, "read_into", None)) and getattr(dataset, "transform", None) is None


def sample_seed(base_seed: int, item: int) -> int:
    """Seed of torch's generator while sample ``item`` is read in an iteration with ``base_seed``."""
    return int(np.random.SeedSequence([base_seed % 2**64, item]).generate_state(1, np.uint64)[0] >> 1)


def fill_slot(dataset: Any, slot: BatchSlot, indices: Sequence[int], base_seed: int) -> None:
    """Read samples ``indices`` into the first rows of ``slot``, each with its :func:`sample_seed`."""
    for r, item in enumerate(indices):
        # The CPU generator only (the jitter's): torch.manual_seed would also reseed a CUDA trainer's generators.
        torch.default_generator.manual_seed(sample_seed(base_seed, item))
        dataset.read_into(item, slot.row(r))


def _worker(dataset: Any, layout: SlotLayout, tasks, results, parent: tuple[int, bool]) -> None:
    """A worker process: fill the slots the main process names until it sends None.

    ``parent`` is (the main process's pid, whether the thread that started
    the worker is its main thread): the worker dies with that process
    (:func:`base.die_with_parent`), not only when it is told to stop.
    """
    die_with_parent(*parent)
    torch.set_num_threads(1)
    slots: dict[int, BatchSlot] = {}
    while True:
        task = tasks.get()
        if task is None:
            return
        generation, number, slot_id, indices, base_seed, storage = task
        if storage is not None:
            slots[slot_id] = layout.wrap(storage)
        try:
            fill_slot(dataset, slots[slot_id], indices, base_seed)
            results.put((generation, number, None))
        except Exception as exc:  # noqa: BLE001 - sent to the main process, raised there
            results.put((generation, number, _portable(exc)))


def _portable(exc: Exception) -> tuple[Optional[Exception], str]:
    """The exception if it pickles, and its traceback text."""
    text = traceback.format_exc()
    try:
        pickle.loads(pickle.dumps(exc))
    except Exception:  # noqa: BLE001 - any pickling failure: send the text only
        return None, text
    return exc, text


class ShardLoader:
    """Batches of a :class:`~monorec.data.ShardDataset`, as ``DataLoader(dataset, ...)`` would give them.

    Args:
        dataset: the shard dataset (no ``transform``; anything with
            ``read_into(item, out)`` and ``dataset[0]`` works).
        batch_size: samples per batch (ignored with ``batch_sampler``).
        shuffle: random order (from ``generator``).
        batch_sampler: explicit lists of indices, one per batch.
        num_workers: worker processes; 0 = read in this process.
        generator: torch generator of the order and the jitter seeds; None =
            torch's global generator.
        drop_last: drop a last batch smaller than ``batch_size``.
        timeout: seconds to wait for one batch from the workers (0 = no
            limit); past it the worker that reads the batch is killed and a
            ``TimeoutError`` names it (worker index and pid).
        multiprocessing_context: start method of the workers (``"fork"``,
            ``"spawn"``, a context); None = the platform's default.

    One iteration at a time: starting a new one ends the one before (as with
    a DataLoader's persistent workers). Workers start with the first
    iteration and stay until :meth:`close` or until the loader is collected.

    Raises:
        ValueError: bad arguments, an empty dataset, or one with a transform.
    """

    def __init__(
        self,
        dataset: Any,
        batch_size: int = 1,
        shuffle: bool = False,
        *,
        batch_sampler: Optional[Iterable[Sequence[int]]] = None,
        num_workers: int = 0,
        generator: Optional[torch.Generator] = None,
        drop_last: bool = False,
        timeout: float = 0,
        multiprocessing_context: Any = None,
    ) -> None:
        if num_workers < 0:
            raise ValueError(f"num_workers must be >= 0, got {num_workers}")
        if len(dataset) == 0:
            raise ValueError("the dataset is empty")
        if getattr(dataset, "transform", None) is not None:
            raise ValueError("ShardLoader cannot apply a dataset's transform; use a DataLoader for that")
        if batch_sampler is None:
            if batch_size < 1:
                raise ValueError(f"batch_size must be >= 1, got {batch_size}")
            order = RandomSampler(dataset, generator=generator) if shuffle else SequentialSampler(dataset)
            batch_sampler = BatchSampler(order, batch_size, drop_last)
        else:
            batch_sampler = [list(b) for b in batch_sampler]
            batch_size = max((len(b) for b in batch_sampler), default=1)
        self.dataset, self.batch_sampler, self.num_workers = dataset, batch_sampler, num_workers
        self.generator, self.timeout = generator, timeout
        if isinstance(multiprocessing_context, str) or multiprocessing_context is None:
            multiprocessing_context = multiprocessing.get_context(multiprocessing_context)
        self._context = multiprocessing_context
        with torch.random.fork_rng(devices=[]):  # a jittered template read must not move the caller's generator
            self.layout = SlotLayout(dataset[0], batch_size)
        self._slots: list[BatchSlot] = []
        self._reserved: set[int] = set()
        self._in_flight: dict[tuple[int, int], int] = {}  # (iteration, batch number) -> slot being filled
        self._generation = 0
        self._workers: list = []
        self._finalizer = None

    def __len__(self) -> int:
        return len(self.batch_sampler)

    def __iter__(self) -> Iterator[Any]:
        self._generation += 1
        base = torch.empty((), dtype=torch.int64).random_(generator=self.generator).item()
        batches = [list(b) for b in self.batch_sampler]
        if self.num_workers == 0:
            return self._in_process(batches, base)
        self._start_workers()
        return self._from_workers(batches, base, self._generation)

    # --------------------------------------------------------------- slots

    def _free_slot(self) -> int:
        """A slot no batch in flight and no caller's tensor uses (a new one if none is)."""
        for i, slot in enumerate(self._slots):
            if i not in self._reserved and not slot.in_use():
                self._reserved.add(i)
                return i
        self._slots.append(self.layout.allocate())
        self._reserved.add(len(self._slots) - 1)
        return len(self._slots) - 1

    def _yield(self, slot_id: int, n: int) -> Any:
        batch = self._slots[slot_id].batch(n)
        self._reserved.discard(slot_id)  # from now on the caller's views keep it in use
        return batch

    # ---------------------------------------------------------- in process

    def _in_process(self, batches: list[list[int]], base: int) -> Iterator[Any]:
        for number, indices in enumerate(batches):
            slot_id = self._free_slot()
            try:
                with torch.random.fork_rng(devices=[]):  # the caller's generator state is left as it was
                    fill_slot(self.dataset, self._slots[slot_id], indices, base)
            except BaseException:
                self._reserved.discard(slot_id)  # a failed read must not keep its slot
                raise
            yield self._yield(slot_id, len(indices))

    # ------------------------------------------------------------- workers

    def _start_workers(self) -> None:
        if self._workers:
            return
        ctx = self._context
        self._results = ctx.Queue()
        # PDEATHSIG follows the creating thread: only the main thread is sure to outlive the workers.
        parent = (os.getpid(), threading.current_thread() is threading.main_thread())
        for w in range(self.num_workers):
            tasks = ctx.SimpleQueue()
            proc = ctx.Process(
                target=_worker,
                args=(self.dataset, self.layout, tasks, self._results, parent),
                daemon=True,
                name=f"shard-{w}",
            )
            proc.start()
            self._workers.append((proc, tasks, set()))
        self._finalizer = weakref.finalize(self, _stop, list(self._workers))

    def _send(self, worker: int, generation: int, number: int, indices: list[int], base: int) -> None:
        proc, tasks, known = self._workers[worker]
        slot_id = self._free_slot()
        storage = None if slot_id in known else self._slots[slot_id].storage
        known.add(slot_id)
        tasks.put((generation, number, slot_id, indices, base, storage))
        self._in_flight[(generation, number)] = slot_id

    def _from_workers(self, batches: list[list[int]], base: int, generation: int) -> Iterator[Any]:
        done: dict[int, Any] = {}  # batch number -> error or None
        sent = 0
        for number in range(len(batches)):
            while sent < len(batches) and sent - number < PREFETCH * self.num_workers:
                self._send(sent % self.num_workers, generation, sent, batches[sent], base)
                sent += 1
            deadline = time.monotonic() + self.timeout if self.timeout else None
            while number not in done:
                if self._generation != generation:
                    raise RuntimeError("a newer iteration of this ShardLoader started: one iteration at a time")
                got_generation, got, error = self._next_result(deadline, number % self.num_workers, number)
                if got_generation == generation:
                    done[got] = error
                else:  # a batch of an iteration left early: its slot is free again
                    self._reserved.discard(self._in_flight.pop((got_generation, got), None))
            error = done.pop(number)
            slot_id = self._in_flight.pop((generation, number))
            if error is not None:
                self._reserved.discard(slot_id)
                _raise_worker_error(error, number)
            yield self._yield(slot_id, len(batches[number]))

    def _next_result(self, deadline: Optional[float], waited_for: int, number: int) -> tuple:
        """The next result of any worker; raises when one died or ``deadline`` passed.

        Args:
            deadline: ``time.monotonic()`` by which batch ``number`` must have
                come (None = no limit).
            waited_for: the worker that reads batch ``number``.
            number: the batch waited for (for messages).

        Raises:
            RuntimeError: a worker exited.
            TimeoutError: the deadline passed; the message names the worker and its pid.
        """
        while True:
            wait = POLL_S if deadline is None else max(min(POLL_S, deadline - time.monotonic()), 0.0)
            try:
                return self._results.get(timeout=wait)
            except queue.Empty:
                pass
            for w, (proc, _, _) in enumerate(self._workers):
                if not proc.is_alive():
                    self.close()
                    raise RuntimeError(f"ShardLoader worker {w} (pid {proc.pid}) exited with code {proc.exitcode}")
            if deadline is not None and time.monotonic() >= deadline:
                proc = self._workers[waited_for][0]
                _kill(proc)  # stuck or stopped (SIGSTOP): SIGTERM would wait for it for ever
                self.close()
                raise TimeoutError(
                    f"ShardLoader worker {waited_for} (pid {proc.pid}) gave no batch within the timeout of "
                    f"{self.timeout:g} s (batch {number} of this pass): it is stuck or stopped, so it was killed"
                )

    def close(self) -> None:
        """Stop the worker processes (they also stop when the loader is garbage-collected)."""
        if self._finalizer is not None:
            self._finalizer()
        self._workers, self._finalizer = [], None
        self._reserved.clear()
        self._in_flight.clear()


def _stop(workers: list) -> None:
    for proc, tasks, _ in workers:
        if proc.is_alive():
            try:
                tasks.put(None)
            except (OSError, ValueError):
                pass
    for proc, _, _ in workers:
        proc.join(JOIN_S)
        if proc.is_alive():
            proc.terminate()
            proc.join(JOIN_S)
        if proc.is_alive():  # stopped (SIGSTOP) or ignoring SIGTERM
            _kill(proc)


def _kill(proc) -> None:
    """SIGKILL a worker and reap it (a stopped process dies of SIGKILL too)."""
    if proc.is_alive():
        proc.kill()
        proc.join(JOIN_S)


def _raise_worker_error(error: tuple[Optional[Exception], str], number: int) -> None:
    exc, text = error
    if exc is None:
        raise RuntimeError(f"batch {number} failed in a ShardLoader worker:\n{text}")
    exc.add_note(f"(raised in a ShardLoader worker while reading batch {number}; its traceback:)\n{text}")
    raise exc
