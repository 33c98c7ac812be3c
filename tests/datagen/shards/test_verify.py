"""datagen.shards.verify: every flipped byte, missing shard and bad sample is found."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
from helpers.shard_fakes import fake_dataset, write_masks

from datagen.config import load_pipeline_config
from datagen.shards import build_shards, verify_shards
from monorec import data as contract

TINY = ["data.target_size=[32,64]", "shards.samples_per_shard=2"]


@pytest.fixture(scope="module")
def pristine(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("verify")
    root = fake_dataset(tmp, range(6), sparse=(1, 2), gt=(2, 3))
    masks = write_masks(tmp / "masks", "00", range(6), moving=(2,))
    build_shards(root, ["00"], load_pipeline_config(None, TINY), tmp / "shards", masks)
    return tmp / "shards"


@pytest.fixture
def shards(pristine, tmp_path):
    out = tmp_path / "shards"
    out.mkdir()
    for p in pristine.glob("*"):  # the manifest and the shards (not the engine's .work folder)
        if p.is_file():
            (out / p.name).write_bytes(p.read_bytes())
    return out


def _flip(path, offset):
    data = bytearray(path.read_bytes())
    data[offset] ^= 0x01
    path.write_bytes(bytes(data))


def _offsets(path):
    """Byte offsets to flip: superblock, HDF5 metadata, image, depth and mask chunks, the last byte."""
    with h5py.File(path, "r") as h:
        chunk = lambda name, i: h[name].id.get_chunk_info(i).byte_offset  # noqa: E731
        inside = [
            chunk(contract.IMAGES, 1) + 1234,
            chunk(contract.SPARSE_DEPTH, 0) + 3,
            chunk(contract.MVOBJ_MASK, 1) + 1,
            h[contract.POSES].id.get_offset() + 7,
        ]
    size = path.stat().st_size
    return [0, 100, size // 2] + inside + [size - 1]


def test_clean_shards_verify(pristine):
    report = verify_shards(pristine)
    assert report.ok and (report.shards, report.samples) == (2, 4)


def test_every_flipped_byte_is_detected(shards):
    path = shards / "shard-00001.h5"
    original = path.read_bytes()
    for offset in _offsets(path):
        _flip(path, offset)
        report = verify_shards(shards)
        assert not report.ok, offset
        assert [b.file for b in report.bad_shards][:1] == ["shard-00001.h5"], offset
        assert all(b.file == "shard-00001.h5" for b in report.bad_samples), offset
        path.write_bytes(original)
    assert verify_shards(shards).ok


def test_flipped_pixel_names_the_sample(shards):
    path = shards / "shard-00001.h5"
    with h5py.File(path, "r") as h:
        offset = h[contract.IMAGES].id.get_chunk_info(1).byte_offset + 10
    _flip(path, offset)
    report = verify_shards(shards)
    assert [(b.file, b.index, b.frame_id) for b in report.bad_samples] == [("shard-00001.h5", 1, 4)]
    assert "checksum" in report.bad_samples[0].reason and "SHA-256" in report.bad_shards[0].reason


def test_rewritten_values_and_shapes(shards):
    with h5py.File(shards / "shard-00000.h5", "r+") as h:
        h[contract.POSES][0, 0, 0, 3] += 1.0
    report = verify_shards(shards)
    assert [(b.index, b.frame_id) for b in report.bad_samples] == [(0, 1)]
    with h5py.File(shards / "shard-00000.h5", "r+") as h:
        del h[contract.GT_DEPTH]
        h.create_dataset(contract.GT_DEPTH, data=np.zeros((2, 32, 63), np.float32))
    report = verify_shards(shards)
    assert any("shape" in b.reason for b in report.bad_shards)


def test_missing_shard_and_unlisted_file(shards):
    (shards / "shard-00000.h5").rename(shards / "shard-00009.h5")
    report = verify_shards(shards)
    assert [(b.file, b.reason) for b in report.bad_shards] == [("shard-00000.h5", "missing")]
    assert len(report.bad_samples) == 2 and report.unlisted == ["shard-00009.h5"]


def test_manifest_errors(shards, tmp_path):
    with pytest.raises(FileNotFoundError):
        verify_shards(tmp_path / "nothing")
    m = json.loads((shards / "manifest.json").read_text())
    m["schema_version"] = contract.SHARD_SCHEMA_VERSION + 1
    (shards / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(contract.ShardError, match="newer"):
        verify_shards(shards)
