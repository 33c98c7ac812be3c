"""OUT's mask files (datagen/out/mask_files.py): official-loader conventions, atomic writes, determinism, readers."""

import json
import os

import numpy as np
import pytest
import torch
from helpers.out_results import H, W, result

from datagen.out import mask_files, names


def test_mask_as_the_official_loader_reads_it(tmp_path):
    r = result()
    path = mask_files.write_mask(tmp_path, "07", 168, r.mask, target_hw=(H, W))
    # The official KittiOdometryDataset: np.load, float32 tensor, unsqueeze(0).
    loaded = torch.tensor(np.load(path), dtype=torch.float32).unsqueeze(0)
    assert loaded.shape == (1, H, W) and loaded.sum() == 12
    back = mask_files.read_mask(tmp_path, "07", 168)
    assert back.dtype == bool and np.array_equal(back, r.mask)
    assert mask_files.list_masks(tmp_path, "07") == {168: path}


def test_mask_bytes_are_deterministic(tmp_path):
    mask = result().mask
    a = mask_files.write_mask(tmp_path / "a", "00", 1, mask).read_bytes()
    b = mask_files.write_mask(tmp_path / "b", "00", 1, mask.astype(np.uint8)).read_bytes()  # 0/1 accepted
    assert a == b
    np.save(tmp_path / "ref.npy", mask)
    assert a == (tmp_path / "ref.npy").read_bytes()


def test_mask_checks(tmp_path):
    with pytest.raises(ValueError, match="target size"):
        mask_files.write_mask(tmp_path, "00", 1, np.zeros((H, W), bool), target_hw=(H, W + 1))
    with pytest.raises(ValueError, match="bool or 0/1"):
        mask_files.write_mask(tmp_path, "00", 1, np.full((H, W), 2, np.uint8))
    with pytest.raises(ValueError, match=r"\(H, W\)"):
        mask_files.write_mask(tmp_path, "00", 1, np.zeros((1, H, W), bool))
    with pytest.raises(FileNotFoundError, match="000009.npy: mask not found"):
        mask_files.read_mask(tmp_path, "00", 9)


def test_index_mask_keys_and_order(tmp_path):
    path = mask_files.write_index_mask(tmp_path, "07", {10: True, 9: False, 168: True, 0: False})
    text = path.read_text()
    assert list(json.loads(text)) == ["0", "9", "10", "168"]  # frame order, no zero padding
    assert mask_files.read_index_mask(tmp_path, "07") == {0: False, 9: False, 10: True, 168: True}
    # The official loader keeps frame k when str(k) is a key with value true.
    m = json.loads(text)
    kept = [k for k in range(200) if str(k) in m and m[str(k)]]
    assert kept == [10, 168]


def test_index_from_masks(tmp_path):
    mask_files.write_mask(tmp_path, "00", 3, result(True).mask)
    mask_files.write_mask(tmp_path, "00", 12, result(False).mask)
    assert mask_files.index_mask_from_masks(tmp_path, "00") == {3: True, 12: False}


def test_atomic_write_leaves_no_partial_file(tmp_path, monkeypatch):
    target = tmp_path / "sequences/00/mvobj_mask/000001.npy"

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk full"):
        mask_files.write_mask(tmp_path, "00", 1, result().mask)
    assert not target.exists()
    assert list(target.parent.iterdir()) == []
    monkeypatch.undo()
    mask_files.write_mask(tmp_path, "00", 1, result().mask)
    assert [p.name for p in target.parent.iterdir()] == ["000001.npy"]


def test_ignore_mask_beside_the_mask(tmp_path):
    assert names.ignore_path(tmp_path, "07", 168) == tmp_path / "sequences/07/mvobj_ignore/000168.npy"
    ignore = np.zeros((H, W), bool)
    ignore[5:7, 0:4] = True
    path = mask_files.write_ignore(tmp_path, "07", 168, ignore, (H, W))
    loaded = np.load(path)
    assert loaded.dtype == bool and np.array_equal(loaded, ignore)
    assert np.array_equal(mask_files.read_ignore(tmp_path, "07", 168), ignore)
    assert path.read_bytes() == mask_files.write_ignore(tmp_path / "b", "07", 168, ignore).read_bytes()
    with pytest.raises(ValueError, match="target size"):
        mask_files.write_ignore(tmp_path, "07", 1, ignore, (H + 1, W))
    # The mask folder (what the official loader lists) holds masks only.
    mask_files.write_mask(tmp_path, "07", 168, result().mask)
    assert list(mask_files.list_masks(tmp_path, "07")) == [168]
