"""datagen.readers.text_files: calibration, poses and times that are not text fail naming the file."""

import numpy as np
import pytest
from helpers.fakes import write_kitti

from datagen.config import load_pipeline_config
from datagen.errors import DatasetError
from datagen.readers import open_sequence
from datagen.readers.text_files import read_text_file

RANDOM = bytes(np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8))


def test_text_is_returned(tmp_path):
    (tmp_path / "a.txt").write_text("P2: 1 2 3\n")
    assert read_text_file(tmp_path / "a.txt", "calibration file") == "P2: 1 2 3\n"


def test_random_bytes_name_the_file_and_the_byte(tmp_path):
    (tmp_path / "calib.txt").write_bytes(RANDOM)
    with pytest.raises(DatasetError, match=r"calib.txt: calibration file is not UTF-8 text \(undecodable byte"):
        read_text_file(tmp_path / "calib.txt", "calibration file")


def test_nul_bytes_are_not_text(tmp_path):
    (tmp_path / "p.txt").write_bytes(b"1 0 0 0\x00\n")
    with pytest.raises(DatasetError, match="not a text file"):
        read_text_file(tmp_path / "p.txt", "poses file")


@pytest.mark.parametrize("target", ["sequences/00/calib.txt", "poses/00.txt"])
def test_readers_refuse_undecodable_metadata(tmp_path, target):
    root = write_kitti(tmp_path / "ds")
    (root / target).write_bytes(RANDOM)
    with pytest.raises(DatasetError, match=f"{target}: .* is not UTF-8 text"):
        open_sequence(root, "00", load_pipeline_config(None, ["data.target_size=[32,64]"]).data)
