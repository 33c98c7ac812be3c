"""OUT's names (datagen/out/names.py): every path of the layout, and what a name may be."""

import pytest

from datagen.out import names


def test_paths(tmp_path):
    assert names.mask_path(tmp_path, "07", 168) == tmp_path / "sequences/07/mvobj_mask/000168.npy"
    assert names.index_mask_path(tmp_path, "07") == tmp_path / "sequences/07/index_mask.json"
    assert names.aux_json_path(tmp_path, "07", 5) == tmp_path / "sequences/07/aux/000005.json"
    assert names.preview_path(tmp_path, "07", 5) == tmp_path / "sequences/07/aux/000005.png"
    assert names.summary_path(tmp_path) == tmp_path / "summary.json"
    with pytest.raises(ValueError):
        names.mask_path(tmp_path, "../x", 1)
    with pytest.raises(ValueError):
        names.mask_path(tmp_path, "07", -1)
