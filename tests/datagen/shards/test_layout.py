"""datagen.shards.layout: datasets, shapes and filters of a shard."""

from __future__ import annotations

import numpy as np
import pytest

from datagen.shards.layout import ShardLayout, chunk_samples
from monorec import data as contract
from monorec.frames import frame_offsets


def _layout(**kw) -> ShardLayout:
    base = dict(
        target_hw=(32, 64),
        frame_offsets=(-2, -1, 1, 2),
        dilation=1,
        stereo=True,
        masks=True,
        sparse_depth=False,
        gt_depth=True,
    )
    return ShardLayout(**{**base, **kw})


def test_views_in_official_order():
    assert _layout().views == ["keyframe", "frame-2", "frame-1", "frame+1", "frame+2", "stereo"]
    assert _layout(stereo=False, frame_offsets=(-1, 1)).views == ["keyframe", "frame-1", "frame+1"]
    assert frame_offsets(4, 2) == [-4, -2, 2, 4]


def test_only_present_targets_and_masks_are_datasets():
    shapes = _layout().sample_shapes()
    assert shapes[contract.IMAGES] == ((6, 3, 32, 64), np.uint8)
    assert shapes[contract.POSES] == ((6, 4, 4), np.float32)
    assert contract.GT_DEPTH in shapes and contract.SPARSE_DEPTH not in shapes and contract.MVOBJ_MASK in shapes
    assert contract.MVOBJ_MASK not in _layout(masks=False).sample_shapes()
    assert contract.MVOBJ_IGNORE not in shapes
    assert _layout(ignore=True).sample_shapes()[contract.MVOBJ_IGNORE] == ((32, 64), np.uint8)


def test_filters_and_chunks():
    lay = _layout(image_compression="lzf", target_compression="gzip", compression_level=3)
    check = {"fletcher32": True}
    assert lay.filter_of(contract.IMAGES) == {"compression": "lzf"}  # images: CRC-32 in image_crc32
    assert lay.filter_of(contract.GT_DEPTH) == {"compression": "gzip", "compression_opts": 3, **check}
    assert lay.filter_of(contract.POSES) == check
    assert _layout().filter_of(contract.IMAGES) == {}
    assert _layout(image_check="fletcher32").filter_of(contract.IMAGES) == check
    assert _layout(fletcher32=False).filter_of(contract.POSES) == {}
    assert lay.sample_shapes()[contract.IMAGE_CRC32] == ((), np.uint32)
    assert contract.IMAGE_CRC32 not in _layout(image_check="none").sample_shapes()
    with pytest.raises(ValueError, match="unknown image check"):
        _layout(image_check="md5").sample_shapes()
    assert chunk_samples(contract.IMAGES) == 1 and chunk_samples(contract.FRAME_ID) is None
    assert lay.chunks_of(contract.POSES, 5, (6, 4, 4)) == (5, 6, 4, 4)  # one checked chunk per shard
    assert _layout(fletcher32=False).chunks_of(contract.POSES, 5, (6, 4, 4)) is None
    assert lay.chunks_of(contract.MVOBJ_IGNORE, 5, (32, 64)) == (1, 32, 64)
    plain = lay.as_plain()
    assert plain["datasets"][contract.IMAGES] == {
        "shape": [6, 3, 32, 64],
        "dtype": "|u1",
        "chunk_samples": 1,
        "compression": "lzf",
        "checksum": "crc32",
    }
    assert plain["datasets"][contract.GT_DEPTH]["compression"] == "gzip-3"
    assert plain["datasets"][contract.POSES]["checksum"] == "fletcher32"
    assert (plain["image_axes"], plain["chunk_checksum"], plain["image_checksum"], plain["ignore"]) == (
        "VCHW",
        "fletcher32",
        "crc32",
        False,
    )
    with pytest.raises(ValueError, match="unknown HDF5 compression"):
        _layout(image_compression="zstd").filter_of(contract.IMAGES)
