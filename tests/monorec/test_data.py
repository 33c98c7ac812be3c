"""monorec.data.ShardDataset: equal to the readers, worker-safe, and strict about bad input."""

from __future__ import annotations

import json
import subprocess
import sys

import h5py
import numpy as np
import pytest
import torch
from helpers.shard_fakes import assert_samples_equal, fake_dataset, reader_sample, write_masks
from torch.utils.data import DataLoader

from datagen.config import load_pipeline_config
from datagen.readers import open_sequence
from datagen.shards import build_shards
from monorec import data as contract
from monorec.data import ShardDataset, ShardError

pytestmark = pytest.mark.filterwarnings("ignore:.*hold no depth targets:UserWarning")

TINY = ["data.target_size=[32,64]", "shards.samples_per_shard=2"]
FRAMES = range(6)  # samples: keyframes 1..4
MOVING = (2, 4)


@pytest.fixture
def built(tmp_path):
    """Shards of a tiny dataset with DVSO depth on some frames, GT on others, and masks."""
    root = fake_dataset(tmp_path, FRAMES, sparse=(1, 2), gt=(2, 3))
    masks = write_masks(tmp_path / "masks", "00", FRAMES, moving=MOVING)
    cfg = load_pipeline_config(None, TINY)
    build_shards(root, ["00"], cfg, tmp_path / "shards", masks)
    return root, masks, cfg, tmp_path / "shards"


def test_samples_equal_the_readers(built):
    root, masks, cfg, shards = built
    reader = open_sequence(root, "00", cfg.data)
    for target in ("sparse", "gt"):
        ds = ShardDataset(shards, target=target)
        assert len(ds) == 4
        for i, frame in enumerate(range(1, 5)):
            assert_samples_equal(ds[i], reader_sample(reader, frame, masks=masks, target=target))


def test_sparse_target_falls_back_to_gt_where_dvso_is_empty(built):
    *_, shards = built
    by_frame = {int(s["image_id"]): t for s, t in (ShardDataset(shards)[i] for i in range(4))}
    gt = {int(s["image_id"]): t for s, t in (ShardDataset(shards, target="gt")[i] for i in range(4))}
    assert torch.equal(by_frame[3], gt[3])  # frame 3: GT only
    assert (by_frame[4] == 0).all()  # frame 4: neither
    assert not torch.equal(by_frame[2], gt[2])  # frame 2: DVSO first, GT in its holes
    holes = by_frame[2] == 0
    assert (gt[2][holes] == 0).all()


def test_real_kitti_frame_169(kitti_example, tmp_path):
    cfg = load_pipeline_config(None)
    masks = write_masks(tmp_path / "masks", "07", [169], hw=(256, 512), moving=(169,))
    build_shards(kitti_example, ["07"], cfg, tmp_path / "shards", masks)
    ds = ShardDataset(tmp_path / "shards")
    assert len(ds) == 1
    reader = open_sequence(kitti_example, "07", cfg.data)
    got = ds[0]
    assert_samples_equal(got, reader_sample(reader, 169, masks=masks))
    k = got[0]["keyframe_intrinsics"]
    assert k[0, 0] == pytest.approx(489.2307, abs=1e-4) and k[0, 2] == pytest.approx(248.3112, abs=1e-4)
    assert got[0]["stereoframe_pose"][0, 3] != got[0]["keyframe_pose"][0, 3]


def test_only_moving_keeps_non_empty_masks(built):
    *_, shards = built
    ds = ShardDataset(shards, only_moving=True)
    assert sorted(int(ds[i][0]["image_id"]) for i in range(len(ds))) == list(MOVING)
    assert all(ds[i][0]["mvobj_mask"].sum() > 0 for i in range(len(ds)))
    assert 0 < ds.moving_pixel_ratio < 1


@pytest.mark.parametrize("method", ["fork", "spawn"])
def test_dataloader_workers(built, method):
    *_, shards = built
    ds = ShardDataset(shards)
    ds[0]  # opens a shard in the parent: the workers must not reuse that handle
    loader = DataLoader(ds, batch_size=2, num_workers=2, shuffle=False, multiprocessing_context=method)
    ids = []
    for b, (sample, target) in enumerate(loader):
        assert sample["keyframe"].shape == (2, 3, 32, 64) and sample["keyframe"].dtype == torch.float32
        assert sample["sequence"].shape == (2, 1) and sample["sequence"].dtype == torch.int32
        assert len(sample["frames"]) == 2 and sample["mvobj_mask"].shape == (2, 1, 32, 64)
        assert target.shape == (2, 1, 32, 64)
        direct = [ds[2 * b + i] for i in range(2)]
        assert torch.equal(sample["keyframe"], torch.stack([d[0]["keyframe"] for d in direct]))
        assert torch.equal(target, torch.stack([d[1] for d in direct]))
        ids += sample["image_id"].flatten().tolist()
    assert ids == [1, 2, 3, 4]


def test_reopens_after_pid_change(built, monkeypatch):
    *_, shards = built
    ds = ShardDataset(shards)
    ds[0]
    stale = ds._open[0]["file"]
    ds._pid = -1  # as if this process were a fork of the one that opened the file
    ds[1]
    assert ds._open[0]["file"] is not stale


def test_frame_count_subset_and_too_many(tmp_path):
    root = fake_dataset(tmp_path, range(7))
    cfg = load_pipeline_config(None, TINY + ["data.frame_count=4"])
    build_shards(root, ["00"], cfg, tmp_path / "shards", None)
    reader = open_sequence(root, "00", cfg.data)
    ds = ShardDataset(tmp_path / "shards", frame_count=2, return_mvobj_mask=False)
    assert_samples_equal(ds[0], reader_sample(reader, 2, frame_count=2))
    with pytest.raises(ShardError, match="frame_count=6"):
        ShardDataset(tmp_path / "shards", frame_count=6, return_mvobj_mask=False)


def test_color_augmentation_one_draw_per_sample(built):
    *_, shards = built
    torch.manual_seed(0)
    ds = ShardDataset(shards, color_augmentation=True)
    plain = ShardDataset(shards)
    a, _ = ds[1]
    assert not torch.equal(a["keyframe"], plain[1][0]["keyframe"])
    assert a["keyframe"].min() >= -0.5 and a["keyframe"].max() <= 0.5
    same = torch.from_numpy(np.random.default_rng(0).integers(0, 255, (1, 3, 8, 8), dtype=np.uint8)).repeat(4, 1, 1, 1)
    out = ds._augment(same)
    assert all(torch.equal(out[0], out[v]) for v in range(4)) and not torch.equal(out[0], same[0])


def test_non_numeric_sequence_maps_to_its_index(tmp_path):
    root = fake_dataset(tmp_path, range(3), seq="city")
    build_shards(root, ["city"], load_pipeline_config(None, TINY), tmp_path / "shards", None)
    ds = ShardDataset(tmp_path / "shards", return_mvobj_mask=False)
    assert ds[0][0]["sequence"].tolist() == [0] and ds.sequence_names == ["city"]


def test_monocular_shards(tmp_path):
    root = fake_dataset(tmp_path, range(4), stereo=False)
    build_shards(root, ["00"], load_pipeline_config(None, TINY), tmp_path / "shards", None)
    with pytest.raises(ShardError, match="monocular"):
        ShardDataset(tmp_path / "shards", return_mvobj_mask=False)
    sample, _ = ShardDataset(tmp_path / "shards", return_stereo=False, return_mvobj_mask=False)[0]
    assert "stereoframe" not in sample


def test_no_masks_refuses_mask_request(tmp_path):
    root = fake_dataset(tmp_path, range(3))
    build_shards(root, ["00"], load_pipeline_config(None, TINY), tmp_path / "shards", None)
    with pytest.raises(ShardError, match="without masks"):
        ShardDataset(tmp_path / "shards")


def test_no_depth_warns_and_gives_zeros(tmp_path):
    root = fake_dataset(tmp_path, range(3))
    build_shards(root, ["00"], load_pipeline_config(None, TINY), tmp_path / "shards", None)
    with pytest.warns(UserWarning, match="no depth targets"):
        ds = ShardDataset(tmp_path / "shards", return_mvobj_mask=False)
    assert (ds[0][1] == 0).all() and ds[0][1].shape == (1, 32, 64)


def test_newer_manifest_schema_refused(built):
    *_, shards = built
    path = shards / contract.MANIFEST_NAME
    manifest = json.loads(path.read_text())
    manifest["schema_version"] = contract.SHARD_SCHEMA_VERSION + 1
    path.write_text(json.dumps(manifest))
    with pytest.raises(ShardError, match="newer") as err:
        ShardDataset(shards)
    assert str(path) in str(err.value)


def test_newer_shard_schema_refused(built):
    *_, shards = built
    with h5py.File(shards / "shard-00001.h5", "r+") as h:
        h.attrs["schema_version"] = contract.SHARD_SCHEMA_VERSION + 1
    with pytest.raises(ShardError, match="shard-00001.h5: shard schema version"):
        ShardDataset(shards)


def test_missing_shard_named(built):
    *_, shards = built
    (shards / "shard-00001.h5").unlink()
    with pytest.raises(ShardError, match="shard-00001.h5: shard listed in the manifest is missing"):
        ShardDataset(shards)


def test_wrong_shapes_named(built):
    *_, shards = built
    with h5py.File(shards / "shard-00000.h5", "r+") as h:
        del h[contract.MVOBJ_MASK]
        h.create_dataset(contract.MVOBJ_MASK, data=np.zeros((2, 16, 64), np.uint8))
    with pytest.raises(ShardError, match=r"shard-00000.h5: dataset 'mvobj_mask' has shape \(2, 16, 64\)"):
        ShardDataset(shards)
    # Found lazily too, when the shards are not checked up front.
    ds = ShardDataset(shards, check_shards=False)
    with pytest.raises(ShardError, match="shard-00000.h5"):
        ds[0]


def test_missing_manifest(tmp_path):
    with pytest.raises(FileNotFoundError, match="manifest.json"):
        ShardDataset(tmp_path)


def test_monorec_does_not_import_datagen():
    code = (
        "import sys, monorec.data; "
        "bad = [m for m in sys.modules if m.split('.')[0] in ('datagen', 'workflows')]; print(bad)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
