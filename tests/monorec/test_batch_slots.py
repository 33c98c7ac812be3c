"""monorec.batch_slots: slot layout, views of a batch, and when a slot is free again."""

from __future__ import annotations

import torch

from monorec.batch_slots import ALIGN, SlotLayout, leaf_at, rebuild, tensor_leaves


def _sample():
    return (
        {
            "image": torch.zeros(3, 4, 5, dtype=torch.uint8),
            "frames": [torch.zeros(2), torch.ones(2)],
            "id": torch.zeros(1, dtype=torch.int32),
        },
        torch.zeros(1, 4, 5),
    )


def test_leaves_paths_and_rebuild_round_trip():
    tree = _sample()
    leaves = dict(tensor_leaves(tree))
    assert list(leaves) == [(0, "image"), (0, "frames", 0), (0, "frames", 1), (0, "id"), (1,)]
    assert leaf_at(tree, (0, "frames", 1)) is tree[0]["frames"][1]
    again = rebuild(tree, leaves)
    assert isinstance(again, tuple) and isinstance(again[0]["frames"], list)
    assert again[0]["frames"][1] is tree[0]["frames"][1]


def test_layout_aligns_each_tensor_and_batches_have_the_collated_shapes():
    layout = SlotLayout(_sample(), batch_size=3)
    assert all(offset % ALIGN == 0 for *_, offset in layout.entries)
    slot = layout.allocate()
    for r in range(3):
        for path, t in slot.row(r).items():
            t.fill_(r + 1)
    sample, target = slot.batch(2)
    assert sample["image"].shape == (2, 3, 4, 5) and sample["image"].dtype == torch.uint8
    assert sample["id"].dtype == torch.int32 and target.shape == (2, 1, 4, 5)
    assert sample["image"][1].eq(2).all() and target[0].eq(1).all()  # rows do not overlap
    assert sample["frames"][0][1].eq(2).all() and sample["id"].flatten().tolist() == [1, 2]


def test_a_slot_is_in_use_while_any_view_of_it_lives():
    slot = SlotLayout(_sample(), batch_size=2).allocate()
    assert not slot.in_use()
    batch = slot.batch(2)
    assert slot.in_use()
    part = batch[0]["frames"][1][1:]  # a view of a view
    del batch
    assert slot.in_use()
    del part
    assert not slot.in_use()
