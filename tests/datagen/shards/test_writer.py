"""datagen.shards.writer: one file, atomic, hashed, deterministic."""

from __future__ import annotations

import zlib

import h5py
import numpy as np
import pytest

from base.files import sha256_file
from datagen.shards.layout import ShardLayout
from datagen.shards.samples import cast_to_layout
from datagen.shards.writer import write_shard
from monorec import data as contract
from monorec import sample_checksum

LAYOUT = ShardLayout((8, 16), (-1, 1), 1, stereo=True, masks=True, sparse_depth=False, gt_depth=True)


def _samples(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    for i in range(n):
        arrays = {}
        for name, (shape, dtype) in LAYOUT.sample_shapes().items():
            arrays[name] = (rng.random(shape) * 200).astype(dtype)
        arrays[contract.FRAME_ID] = np.asarray(i)
        yield cast_to_layout(arrays, LAYOUT)


def test_writes_hashes_and_checksums(tmp_path):
    path = tmp_path / "shard-00000.h5"
    out = write_shard(path, _samples(3), 3, LAYOUT, {"shard_key": "k", "views": LAYOUT.views})
    assert out.sha256 == sha256_file(path) and out.bytes == path.stat().st_size and out.samples == 3
    assert [p.name for p in tmp_path.iterdir()] == ["shard-00000.h5"]
    with h5py.File(path, "r") as h:
        assert h.attrs["schema_version"] == contract.SHARD_SCHEMA_VERSION and h.attrs["shard_key"] == "k"
        assert h[contract.IMAGES].chunks == (1, 4, 3, 8, 16) and h[contract.IMAGES].compression is None
        assert h[contract.GT_DEPTH].compression == "gzip"
        # Schema 2: every dataset but the images is chunked with fletcher32 (the small ones one chunk
        # for the shard); the images' CRC-32 is image_crc32.
        assert all(h[n].fletcher32 for n in h if n != contract.IMAGES) and h[contract.POSES].chunks == (3, 4, 4, 4)
        assert not h[contract.IMAGES].fletcher32
        crcs = [zlib.crc32(h[contract.IMAGES][i].tobytes()) for i in range(3)]
        assert crcs == h[contract.IMAGE_CRC32][()].tolist()
        for i, arrays in enumerate(_samples(3)):
            got = {n: h[n][i] for n in arrays}
            assert sample_checksum(got) == out.checksums[i] == h[contract.SAMPLE_SHA256][i].decode()


def test_same_samples_same_bytes(tmp_path):
    a = write_shard(tmp_path / "a.h5", _samples(2), 2, LAYOUT, {"shard_key": "k"})
    b = write_shard(tmp_path / "b.h5", _samples(2), 2, LAYOUT, {"shard_key": "k"})
    assert a.sha256 == b.sha256


def test_failure_leaves_no_file(tmp_path):
    def broken():
        yield from _samples(1)
        raise RuntimeError("reader died")

    path = tmp_path / "shard-00000.h5"
    with pytest.raises(RuntimeError, match="reader died"):
        write_shard(path, broken(), 2, LAYOUT, {})
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValueError, match="1 samples written, 2 announced"):
        write_shard(path, _samples(1), 2, LAYOUT, {})
    assert list(tmp_path.iterdir()) == []


def test_existing_final_file_survives_a_failed_rewrite(tmp_path):
    path = tmp_path / "shard-00000.h5"
    good = write_shard(path, _samples(2), 2, LAYOUT, {})
    with pytest.raises(ValueError):
        write_shard(path, _samples(1), 2, LAYOUT, {})
    assert sha256_file(path) == good.sha256 and len(list(tmp_path.iterdir())) == 1
