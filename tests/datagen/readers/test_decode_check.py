"""datagen.readers.decode_check: every file a sequence's commands read is decoded; the first bad one is named."""

import numpy as np
import pytest
from helpers.fakes import write_kitti
from helpers.shard_fakes import fake_dataset, write_depth
from PIL import Image

from datagen.config import load_pipeline_config
from datagen.errors import DatasetError
from datagen.readers import open_sequence
from datagen.readers.decode_check import decode_sequence, files_to_decode

DATA = load_pipeline_config(None, ["data.target_size=[32,64]"]).data


def _truncate(path):
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _instances(root, frames=range(4)):
    folder = root / "sequences/00/instances"
    folder.mkdir(parents=True)
    for f in frames:
        Image.fromarray(np.full((40, 100), 1001, np.uint16)).save(folder / f"{f:06d}.png")


def test_counts_every_file(tmp_path):
    root = fake_dataset(tmp_path, range(4), sparse=(1,), gt=(1, 2))
    _instances(root)
    reader = open_sequence(root, "00", DATA)
    ticks = []
    decoded = decode_sequence(reader, "instances", lambda: ticks.append(1))
    assert (decoded.images, decoded.depth_pngs, decoded.instance_pngs) == (8, 3, 4)
    assert len(ticks) == files_to_decode(reader, "instances") == decoded.total == 15


@pytest.mark.parametrize(
    "target", ["image_2/000002.png", "image_3/000001.png", "image_depth_annotated/000002.png", "instances/000003.png"]
)
def test_a_truncated_file_is_named(tmp_path, target):
    root = fake_dataset(tmp_path, range(4), gt=(1, 2))
    _instances(root)
    reader = open_sequence(root, "00", DATA)  # headers are intact: opening passes
    _truncate(root / "sequences/00" / target)
    with pytest.raises(DatasetError, match=f"{target}: cannot (decode|read)"):
        decode_sequence(reader, "instances")


def test_eight_bit_depth_and_instance_pngs_are_refused(tmp_path):
    root = fake_dataset(tmp_path, range(4), gt=(1,))
    Image.fromarray(np.full((40, 100), 9, np.uint8)).save(root / "sequences/00/image_depth_annotated/000001.png")
    with pytest.raises(DatasetError, match="000001.png: depth PNG is 8-bit"):
        decode_sequence(open_sequence(root, "00", DATA))
    root = fake_dataset(tmp_path / "b", range(4))
    _instances(root)
    Image.fromarray(np.full((40, 100), 9, np.uint8)).save(root / "sequences/00/instances/000002.png")
    with pytest.raises(DatasetError, match="000002.png: instance PNG has mode L"):
        decode_sequence(open_sequence(root, "00", DATA), "instances")


def test_a_missing_instance_png_is_named(tmp_path):
    root = fake_dataset(tmp_path, range(4))
    _instances(root, frames=(0, 1, 3))
    with pytest.raises(DatasetError, match="000002.png: instance PNG not found"):
        decode_sequence(open_sequence(root, "00", DATA), "instances")


def test_depth_png_reads_refuse_eight_bit(tmp_path):
    root = write_kitti(tmp_path / "ds")
    write_depth(root, "00", (1,))
    reader = open_sequence(root, "00", DATA)
    assert reader.read_frame(1).gt_inv_depth is not None
    Image.fromarray(np.full((40, 100), 9, np.uint8)).save(root / "sequences/00/image_depth_annotated/000001.png")
    with pytest.raises(DatasetError, match="depth PNG is 8-bit"):
        reader.read_frame(1)  # mid-run: the file is named, not read 256x too deep
