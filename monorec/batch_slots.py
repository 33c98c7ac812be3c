"""Batches in reusable shared memory: a sample's tensors laid out in one block, and when a block is free.

A :class:`BatchSlot` is one shared-memory block holding every tensor of a
batch (``(B, *shape)`` per tensor of a sample, at 64-byte aligned offsets).
Workers write samples into it in place; the main process hands out views of
it. A slot is used again only when no tensor outside the slot refers to its
memory any more (the storage's use count, which counts every view of it:
a batch, or any slice of it, that the caller keeps holds its slot).

Why (docs/shards.md has the figures): a DataLoader stacks every batch into
fresh shared memory; on a virtual machine the page faults of that memory cost
more CPU than reading the sample. Memory that is written again is already
mapped in both processes.

A sample here is a tree of dicts, lists and tuples with tensors at the
leaves, e.g. ``(sample_dict, target)``; a *path* names a leaf by its keys and
indices: ``(0, "frames", 1)`` is ``tree[0]["frames"][1]``.
"""

from __future__ import annotations

from typing import Any, Iterator

import torch

ALIGN = 64  # bytes: each tensor of a slot starts on a cache line
Path = tuple


def tensor_leaves(tree: Any, prefix: Path = ()) -> Iterator[tuple[Path, torch.Tensor]]:
    """(path, tensor) of every tensor in a tree of dicts, lists and tuples, in order."""
    if isinstance(tree, torch.Tensor):
        yield prefix, tree
    elif isinstance(tree, dict):
        for key, value in tree.items():
            yield from tensor_leaves(value, prefix + (key,))
    elif isinstance(tree, (list, tuple)):
        for i, value in enumerate(tree):
            yield from tensor_leaves(value, prefix + (i,))
    else:
        raise TypeError(f"a batch slot holds tensors only; {prefix} is a {type(tree).__name__}")


def leaf_at(tree: Any, path: Path) -> Any:
    """The entry of ``tree`` at ``path``."""
    for key in path:
        tree = tree[key]
    return tree


def rebuild(tree: Any, leaves: dict[Path, torch.Tensor], prefix: Path = ()) -> Any:
    """A tree shaped like ``tree`` with each tensor replaced by ``leaves[path]``."""
    if isinstance(tree, torch.Tensor):
        return leaves[prefix]
    if isinstance(tree, dict):
        return {k: rebuild(v, leaves, prefix + (k,)) for k, v in tree.items()}
    return type(tree)(rebuild(v, leaves, prefix + (i,)) for i, v in enumerate(tree))


def _storage_use_count(storage: torch.UntypedStorage) -> int:
    return torch._C._storage_Use_Count(storage._cdata)


class SlotLayout:
    """Where each tensor of a batch of ``batch_size`` samples shaped like ``template`` lies in a slot.

    Args:
        template: one sample (a tree of tensors), e.g. ``dataset[0]``.
        batch_size: rows per slot.
    """

    def __init__(self, template: Any, batch_size: int) -> None:
        if not hasattr(torch._C, "_storage_Use_Count"):
            raise RuntimeError(f"torch {torch.__version__} cannot count a storage's users; use a DataLoader")
        leaves = list(tensor_leaves(template))
        # The tree's shape only (empty tensors at the leaves): the layout travels to worker processes.
        self.template = rebuild(template, {path: torch.empty(0, dtype=t.dtype) for path, t in leaves})
        self.batch_size = batch_size
        self.entries: list[tuple[Path, tuple[int, ...], torch.dtype, int]] = []
        offset = 0
        for path, t in leaves:
            offset = -(-offset // ALIGN) * ALIGN
            self.entries.append((path, tuple(t.shape), t.dtype, offset))
            offset += batch_size * t.numel() * t.element_size()
        self.nbytes = max(offset, 1)

    def allocate(self) -> "BatchSlot":
        """A new slot in shared memory (it can be sent to a worker process)."""
        return self.wrap(torch.UntypedStorage._new_shared(self.nbytes))

    def wrap(self, storage: torch.UntypedStorage) -> "BatchSlot":
        """The slot whose memory is ``storage`` (in a worker: the storage received from the main process)."""
        tensors = {}
        for path, shape, dtype, offset in self.entries:
            t = torch.empty(0, dtype=dtype)
            element = t.element_size()
            t.set_(storage, offset // element, (self.batch_size, *shape))
            tensors[path] = t
        return BatchSlot(self, storage, tensors)


class BatchSlot:
    """One batch's memory: ``tensors[path]`` is (batch_size, *shape) for each tensor of a sample."""

    def __init__(self, layout: SlotLayout, storage: torch.UntypedStorage, tensors: dict[Path, torch.Tensor]):
        self.layout, self.storage, self.tensors = layout, storage, tensors
        self._baseline = _storage_use_count(storage)

    def row(self, r: int) -> dict[Path, torch.Tensor]:
        """Views of row ``r`` of every tensor (where a worker writes sample ``r`` of the batch)."""
        return {path: t[r] for path, t in self.tensors.items()}

    def batch(self, n: int) -> Any:
        """The first ``n`` rows as a tree shaped like the template: what a DataLoader's collate would give."""
        return rebuild(self.layout.template, {path: t[:n] for path, t in self.tensors.items()})

    def in_use(self) -> bool:
        """Whether any tensor other than the slot's own still refers to its memory."""
        return _storage_use_count(self.storage) > self._baseline
