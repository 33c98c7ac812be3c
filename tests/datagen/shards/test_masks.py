"""datagen.shards.masks: the official mask layout, read strictly."""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers.shard_fakes import write_masks

from datagen.errors import DatasetError
from datagen.out.names import mask_path
from datagen.shards.masks import check_masks_exist, read_index_mask_or_none, read_sample_mask


def test_paths_are_the_official_layout(tmp_path):
    assert mask_path(tmp_path, "07", 169) == tmp_path / "sequences/07/mvobj_mask/000169.npy"


def test_bool_and_01_masks_read_as_uint8(tmp_path):
    write_masks(tmp_path, "00", [0, 1], hw=(4, 8), moving=(1,))
    np.save(mask_path(tmp_path, "00", 0), np.eye(4, 8, dtype=np.float32))
    a, b = read_sample_mask(tmp_path, "00", 0, (4, 8)), read_sample_mask(tmp_path, "00", 1, (4, 8))
    assert a.dtype == b.dtype == np.uint8 and a.sum() == 4 and b.sum() > 0


@pytest.mark.parametrize("bad, message", [(np.zeros((4, 9), bool), "shape"), (np.full((4, 8), 2.0), "bool or 0/1")])
def test_bad_masks_name_the_file(tmp_path, bad, message):
    write_masks(tmp_path, "00", [0], hw=(4, 8))
    np.save(mask_path(tmp_path, "00", 0), bad)
    with pytest.raises(DatasetError, match=message) as err:
        read_sample_mask(tmp_path, "00", 0, (4, 8))
    assert "000000.npy" in str(err.value)


def test_first_missing_mask_is_named(tmp_path):
    write_masks(tmp_path, "00", [1, 2, 4], hw=(4, 8))
    check_masks_exist(tmp_path, [("00", 1), ("00", 2)])
    with pytest.raises(DatasetError, match="000003.npy") as err:
        check_masks_exist(tmp_path, [("00", f) for f in (1, 2, 3, 5)])
    assert "--no-masks" in str(err.value)
    with pytest.raises(DatasetError, match="mask folder not found"):
        check_masks_exist(tmp_path / "nowhere", [("00", 1)])


def test_index_mask(tmp_path):
    assert read_index_mask_or_none(tmp_path, "00") is None
    write_masks(tmp_path, "00", [0, 1], hw=(4, 8), moving=(1,))
    assert read_index_mask_or_none(tmp_path, "00") == {0: False, 1: True}
    (tmp_path / "sequences/00/index_mask.json").write_text("[1, 2")
    with pytest.raises(DatasetError, match="index_mask.json"):
        read_index_mask_or_none(tmp_path, "00")
    (tmp_path / "sequences/00/index_mask.json").write_text(json.dumps({"7": True}))
    assert read_index_mask_or_none(tmp_path, "00") == {7: True}
