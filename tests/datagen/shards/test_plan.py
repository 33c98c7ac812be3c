"""datagen.shards.plan: checked inputs, the layout, shards cut in sample order, shard keys."""

from __future__ import annotations

import numpy as np
import pytest
from helpers.fakes import write_kitti
from helpers.shard_fakes import fake_dataset, write_masks
from helpers.tum_fakes import tum_mono_scene, tum_rgbd_scene
from PIL import Image

from datagen.config import load_pipeline_config
from datagen.errors import DatasetError
from datagen.shards import plan_build

TINY = ["data.target_size=[32,64]", "shards.samples_per_shard=2"]


def test_mixed_stereo_and_monocular_refused(tmp_path):
    root = write_kitti(tmp_path / "ds", seq="00", frames=range(3))
    write_kitti(root, seq="01", frames=range(3), stereo=False)
    with pytest.raises(DatasetError, match="01 are monocular"):
        plan_build(root, ["00", "01"], load_pipeline_config(None, TINY), tmp_path / "out", None)


def test_no_samples_refused(tmp_path):
    root = write_kitti(tmp_path / "ds", frames=(0, 2, 4))
    with pytest.raises(DatasetError, match="no keyframe has all its 2 temporal frames"):
        plan_build(root, ["00"], load_pipeline_config(None, TINY), tmp_path / "out", None)


def test_two_sequences_in_order(tmp_path):
    root = write_kitti(tmp_path / "ds", seq="07", frames=range(4))
    write_kitti(root, seq="03", frames=range(3), seed=5)
    plan = plan_build(root, ["07", "03"], load_pipeline_config(None, TINY), tmp_path / "out", None)
    assert [(k.sequence, k.frame_id) for k in plan.samples] == [("07", 1), ("07", 2), ("03", 1)]
    assert [len(t.samples) for t in plan.tasks] == [2, 1] and plan.build().sequences == ("07", "03")


def test_missing_mask_names_the_first_missing_file(tmp_path):
    root = fake_dataset(tmp_path, range(7))
    masks = write_masks(tmp_path / "masks", "00", range(7))
    (masks / "sequences/00/mvobj_mask/000002.npy").unlink()
    (masks / "sequences/00/mvobj_mask/000004.npy").unlink()
    with pytest.raises(DatasetError, match="000002.npy"):
        plan_build(root, ["00"], load_pipeline_config(None, TINY), tmp_path / "out", masks)
    assert not (tmp_path / "out").exists()


def test_eight_bit_depth_png_refused_before_anything_is_written(tmp_path):
    root = fake_dataset(tmp_path, range(5), gt=(1, 2, 3))
    bad = root / "sequences/00/image_depth_annotated/000002.png"
    Image.fromarray(np.full((40, 100), 7, np.uint8)).save(bad)  # 8-bit: depth*256 cannot fit
    with pytest.raises(DatasetError, match="000002.png: depth PNG is 8-bit"):
        plan_build(root, ["00"], load_pipeline_config(None, TINY), tmp_path / "out", None)
    assert not (tmp_path / "out").exists()


def test_shard_keys_follow_samples_and_inputs(tmp_path):
    root = fake_dataset(tmp_path, range(7))
    cfg = load_pipeline_config(None, TINY)
    a = plan_build(root, ["00"], cfg, tmp_path / "out", None)
    assert [t.key for t in a.tasks] == [t.key for t in plan_build(root, ["00"], cfg, tmp_path / "out", None).tasks]
    write_kitti(root, frames=range(8))  # a frame more (and every image rewritten with the same pixels)
    b = plan_build(root, ["00"], cfg, tmp_path / "out", None)
    assert len(b.tasks) == 3 and [len(t.samples) for t in b.tasks] == [2, 2, 2]
    assert a.tasks[2].key != b.tasks[2].key


def test_tum_layouts_plan_monocular_shards_and_key_the_response(tmp_path):
    tum_rgbd_scene(tmp_path / "rgbd" / "fr3", frames=4, hw=(48, 64))
    plan = plan_build(
        tmp_path / "rgbd", ["fr3"], load_pipeline_config(None, [*TINY, "data.layout=tum-rgbd"]), tmp_path / "o", None
    )
    assert not plan.layout.stereo and plan.layout.gt_depth and not plan.layout.sparse_depth
    tum_mono_scene(tmp_path / "mono" / "seq", frames=5, hw=(48, 64))
    cfg = load_pipeline_config(None, [*TINY, "data.layout=tum-mono"])
    keys = [t.key for t in plan_build(tmp_path / "mono", ["seq"], cfg, tmp_path / "o", None).tasks]
    pcalib = tmp_path / "mono" / "seq" / "pcalib.txt"
    pcalib.write_text(" ".join(str(float(j)) for j in range(256)))  # another response: other pixels
    assert [t.key for t in plan_build(tmp_path / "mono", ["seq"], cfg, tmp_path / "o", None).tasks] != keys
