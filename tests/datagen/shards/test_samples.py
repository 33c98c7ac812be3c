"""datagen.shards.samples: which keyframes are samples, their arrays, their checksums."""

from __future__ import annotations

import numpy as np
import pytest
from helpers.fakes import write_kitti
from helpers.shard_fakes import fake_dataset, write_masks

from datagen.config import load_pipeline_config
from datagen.readers import open_sequence
from datagen.shards.layout import ShardLayout
from datagen.shards.samples import SampleKey, build_sample, plan_samples, sample_keyframes
from monorec import data as contract
from monorec import sample_checksum

TINY = ["data.target_size=[32,64]"]


def _layout(**kw) -> ShardLayout:
    base = dict(
        target_hw=(32, 64),
        frame_offsets=(-1, 1),
        dilation=1,
        stereo=True,
        masks=False,
        sparse_depth=True,
        gt_depth=True,
    )
    return ShardLayout(**{**base, **kw})


def test_keyframes_need_all_temporal_frames(tmp_path):
    root = write_kitti(tmp_path / "ds", frames=(0, 1, 2, 3, 5, 6, 7, 8, 9))  # no frame 4
    reader = open_sequence(root, "00", load_pipeline_config(None, TINY).data)
    assert sample_keyframes(reader, 2, 1) == [1, 2, 6, 7, 8]
    assert sample_keyframes(reader, 2, 2) == [3, 5, 7]  # t-2 and t+2
    assert sample_keyframes(reader, 4, 1) == [7]  # 5, 6, 8, 9
    assert plan_samples([reader], 2, 1) == [SampleKey("00", f) for f in (1, 2, 6, 7, 8)]


def test_build_sample_is_the_readers_output(tmp_path):
    root = fake_dataset(tmp_path, range(4), sparse=(1,), gt=(1, 2))
    reader = open_sequence(root, "00", load_pipeline_config(None, TINY).data)
    arrays = build_sample(reader, 1, _layout(), sequence_index=0)
    key = reader.read_frame(1)
    assert arrays[contract.IMAGES].dtype == np.uint8 and arrays[contract.IMAGES].shape == (4, 3, 32, 64)
    assert arrays[contract.IMAGES].flags.c_contiguous  # stored channel-first (schema 2)
    for v, img in enumerate([key.image, reader.read_image(0), reader.read_image(2), key.stereo_image]):
        np.testing.assert_array_equal(arrays[contract.IMAGES][v], img.transpose(2, 0, 1))
    for v, pose in enumerate([key.pose, reader.pose(0), reader.pose(2), key.stereo_pose]):
        np.testing.assert_array_equal(arrays[contract.POSES][v], pose)
    np.testing.assert_array_equal(arrays[contract.INTRINSICS], key.intrinsics)
    np.testing.assert_array_equal(arrays[contract.SPARSE_DEPTH], key.sparse_inv_depth)
    np.testing.assert_array_equal(arrays[contract.GT_DEPTH], key.gt_inv_depth)
    assert arrays[contract.HAS_SPARSE] == 1 and arrays[contract.HAS_GT] == 1
    no_sparse = build_sample(reader, 2, _layout(), sequence_index=0)
    assert no_sparse[contract.HAS_SPARSE] == 0 and not no_sparse[contract.SPARSE_DEPTH].any()


def test_masks_and_moving_flag(tmp_path):
    root = fake_dataset(tmp_path, range(4))
    masks = write_masks(tmp_path / "m", "00", range(4), moving=(2,))
    reader = open_sequence(root, "00", load_pipeline_config(None, TINY).data)
    layout = _layout(masks=True, sparse_depth=False, gt_depth=False)
    moving = build_sample(reader, 2, layout, 0, masks)
    still = build_sample(reader, 1, layout, 0, masks)
    assert moving[contract.MOVING] == 1 and moving[contract.MOVING_PIXELS] == moving[contract.MVOBJ_MASK].sum() > 0
    assert still[contract.MOVING] == 0 and still[contract.MOVING_PIXELS] == 0
    # index_mask.json is the official flag; it wins over the mask.
    flagged = build_sample(reader, 1, layout, 0, masks, moving_flags={1: True})
    assert flagged[contract.MOVING] == 1


def test_checksum_sees_every_array_and_dtype(tmp_path):
    root = fake_dataset(tmp_path, range(3), gt=(1,))
    reader = open_sequence(root, "00", load_pipeline_config(None, TINY).data)
    arrays = build_sample(reader, 1, _layout(sparse_depth=False), 0)
    base = sample_checksum(arrays)
    assert base == sample_checksum(dict(arrays))
    for name in arrays:
        changed = dict(arrays)
        a = arrays[name].copy()
        a.reshape(-1)[0] = a.reshape(-1)[0] + 1
        changed[name] = a
        assert sample_checksum(changed) != base, name
    retyped = {**arrays, contract.FRAME_ID: arrays[contract.FRAME_ID].astype(np.int32)}
    assert sample_checksum(retyped) != base


def test_wrong_shape_never_reaches_a_shard(tmp_path):
    root = fake_dataset(tmp_path, range(3))
    reader = open_sequence(root, "00", load_pipeline_config(None, TINY).data)
    with pytest.raises(ValueError, match="images has shape"):
        build_sample(reader, 1, _layout(target_hw=(64, 128), sparse_depth=False, gt_depth=False), 0)
