"""monorec.data.ShardDataset: equal to the readers, worker-safe, and strict about bad input."""

from __future__ import annotations

import json
import subprocess
import sys

import h5py
import numpy as np
import pytest
import torch
from helpers.shard_fakes import (
    assert_samples_equal,
    fake_dataset,
    flip_byte,
    image_chunk_offset,
    reader_sample,
    to_schema_1,
    write_depth,
    write_masks,
)
from PIL import Image
from torch.utils.data import DataLoader

from datagen.config import load_pipeline_config
from datagen.readers import open_sequence
from datagen.shards import build_shards
from monorec import data as contract
from monorec.data import ShardDataset, ShardError, to_network

pytestmark = pytest.mark.filterwarnings("ignore:.*hold no (DVSO|GT) depth:UserWarning")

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


def test_sparse_target_is_dvso_only_never_lidar(tmp_path):
    """DVSO on the left half of the image, LiDAR everywhere: the sparse target is zero on the right half."""
    root = fake_dataset(tmp_path, range(4))
    write_depth(root, "00", range(4), folder="image_depth_annotated", density=1.0)  # LiDAR on every pixel
    dvso = root / "sequences" / "00" / "image_depth_sparse"
    dvso.mkdir()
    rng = np.random.default_rng(5)
    for f in range(4):
        v = np.zeros((40, 100), np.uint16)
        v[:, :50] = rng.integers(256, 65535, (40, 50))  # source columns 0..49 only
        Image.fromarray(v).save(dvso / f"{f:06d}.png")
    build_shards(root, ["00"], load_pipeline_config(None, TINY), tmp_path / "shards", None)
    sparse = ShardDataset(tmp_path / "shards", return_mvobj_mask=False)
    gt = ShardDataset(tmp_path / "shards", return_mvobj_mask=False, target="gt")
    reader = open_sequence(root, "00", load_pipeline_config(None, TINY).data)
    # Crop box (10, 0, 90, 40) of 100 x 40 to 64 x 32: source column 50 lands at target column 32.
    right = np.s_[..., 33:]
    for i in range(len(sparse)):
        (s, t), (_, g) = sparse[i], gt[i]
        frame = int(s["image_id"])
        assert torch.equal(t[0], torch.from_numpy(reader.read_frame(frame).sparse_inv_depth))
        assert (t[right] == 0).all() and (g[right] > 0).float().mean() > 0.9  # LiDAR there, never in the target
        assert (t[..., :30] > 0).all()
        known = t > 0
        assert not torch.equal(t[known], g[known])  # DVSO values, not LiDAR ones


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


def test_uint8_images_everything_else_unchanged(built):
    *_, shards = built
    floats, uint8 = ShardDataset(shards), ShardDataset(shards, images="uint8")
    for i in range(len(floats)):
        (s8, t8), (sf, tf) = uint8[i], floats[i]
        images = [s8["keyframe"], s8["stereoframe"], *s8["frames"]]
        assert all(x.dtype == torch.uint8 and x.shape == (3, 32, 64) for x in images)
        assert all(x.is_contiguous() for x in images)  # schema 2 stores them channel-first
        others = [k for k in sf if k not in contract.IMAGE_KEYS]
        assert_samples_equal(({k: s8[k] for k in others}, t8), ({k: sf[k] for k in others}, tf))
        assert_samples_equal((to_network(s8), t8), (sf, tf))


def _batches(shards, images, augment, workers):
    torch.manual_seed(7)  # the jitter's draws in this process (workers: seeded from the loader's generator)
    ds = ShardDataset(shards, images=images, color_augmentation=augment)
    loader = DataLoader(ds, batch_size=2, shuffle=True, num_workers=workers, generator=torch.Generator().manual_seed(3))
    return list(loader)


@pytest.mark.parametrize(("augment", "workers"), [(False, 0), (True, 0), (True, 2)])
def test_to_network_of_uint8_batches_is_the_float_batch_bit_for_bit(built, augment, workers):
    *_, shards = built
    floats = _batches(shards, "float", augment, workers)
    uint8 = _batches(shards, "uint8", augment, workers)
    assert len(floats) == len(uint8) == 2
    for (bf, tf), (b8, t8) in zip(floats, uint8):
        assert b8["keyframe"].dtype == torch.uint8 and b8["keyframe"].shape == (2, 3, 32, 64)
        assert_samples_equal((to_network(b8), t8), (bf, tf))
    if augment:  # the jitter did change the pixels
        plain = _batches(shards, "float", False, workers)
        assert not torch.equal(plain[0][0]["keyframe"], floats[0][0]["keyframe"])


def test_flipped_byte_in_an_image_chunk_fails_that_samples_read(built):
    *_, shards = built
    path = shards / "shard-00001.h5"  # samples: keyframes 3 and 4
    flip_byte(path, image_chunk_offset(path, 1) + 1234)
    ds = ShardDataset(shards)
    with pytest.raises(ShardError, match=r"shard-00001.h5: sample 1 \(sequence 00, frame 4\) cannot be read") as err:
        ds[3]
    assert "damaged" in str(err.value)
    assert int(ds[2][0]["image_id"]) == 3  # the shard's other sample still reads
    # Through a DataLoader worker: the same error (and message) reaches the training process.
    loader = DataLoader(ds, batch_size=1, num_workers=1, multiprocessing_context="fork")
    with pytest.raises(ShardError, match="shard-00001.h5: sample 1"):
        list(loader)


def test_compressed_images_are_read_and_checked(tmp_path):
    root = fake_dataset(tmp_path, range(4), sparse=(1, 2))
    cfg = load_pipeline_config(None, TINY + ["shards.compression=lzf"])
    build_shards(root, ["00"], cfg, tmp_path / "shards", None)
    ds = ShardDataset(tmp_path / "shards", return_mvobj_mask=False)
    reader = open_sequence(root, "00", cfg.data)
    assert not ds._shard(0)["raw_chunks"] and ds.verify_crc  # decompressed by HDF5, then the CRC-32
    assert_samples_equal(ds[0], reader_sample(reader, 1))


def test_schema_1_shards_still_read_and_are_checked(built, tmp_path):
    root, masks, cfg, shards = built
    old = to_schema_1(shards, tmp_path / "v1")
    assert contract.load_manifest(old)["schema_version"] == 1
    reader = open_sequence(root, "00", cfg.data)
    for images in ("float", "uint8"):
        ds = ShardDataset(old, images=images)
        for i, frame in enumerate(range(1, 5)):
            sample, target = ds[i]
            assert_samples_equal((to_network(sample), target), reader_sample(reader, frame, masks=masks))
    damaged = to_schema_1(shards, tmp_path / "v1-damaged")  # a copy no handle of this process has open
    path = damaged / "shard-00001.h5"
    flip_byte(path, image_chunk_offset(path, 1) + 1234)  # no per-chunk checksum: the stored SHA-256 finds it
    with pytest.raises(ShardError, match=r"sample 1 \(sequence 00, frame 4\).*SHA-256"):
        ShardDataset(damaged)[3]
    ShardDataset(damaged, check_reads=False)[3]  # unchecked: reads the damaged pixel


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
    stale = ds._files._open[0]["file"]
    ds._files._pid = -1  # as if this process were a fork of the one that opened the file
    ds[1]
    assert ds._files._open[0]["file"] is not stale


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
    with pytest.warns(UserWarning, match="no DVSO depth"):
        ds = ShardDataset(tmp_path / "shards", return_mvobj_mask=False)
    assert (ds[0][1] == 0).all() and ds[0][1].shape == (1, 32, 64)
    with pytest.warns(UserWarning, match="no GT depth"):
        ShardDataset(tmp_path / "shards", return_mvobj_mask=False, target="gt")


def test_newer_manifest_schema_refused(built):
    *_, shards = built
    path = shards / contract.MANIFEST_NAME
    manifest = json.loads(path.read_text())
    manifest["schema_version"] = contract.SHARD_SCHEMA_VERSION + 1
    path.write_text(json.dumps(manifest))
    with pytest.raises(ShardError, match="newer") as err:
        ShardDataset(shards)
    assert str(path) in str(err.value)


def test_a_manifest_image_size_past_the_limit_is_refused(built):
    *_, shards = built
    path = shards / contract.MANIFEST_NAME
    manifest = json.loads(path.read_text())
    manifest["layout"]["target_size"] = [100000, 200000]
    path.write_text(json.dumps(manifest))
    with pytest.raises(ShardError) as err:
        ShardDataset(shards)
    assert str(err.value) == (
        f"{path}: the manifest's layout target_size must be [H, W], each side 1 to 8192 px (the image size limit), "
        "got [100000, 200000]"
    )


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
