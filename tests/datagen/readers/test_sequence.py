"""SequenceReader: temporal ids (monorec.frames), colour modes (grey refused or converted)."""

import numpy as np
import pytest
from helpers.fakes import write_kitti
from PIL import Image

from datagen.config import load_pipeline_config
from datagen.errors import DatasetError
from datagen.readers import open_sequence
from monorec.frames import frame_offsets


def test_temporal_ids_use_the_shared_offsets(tmp_path):
    root = write_kitti(tmp_path / "ds", frames=tuple(range(9)), size=(40, 100))
    reader = open_sequence(root, "00", load_pipeline_config(None, ["data.target_size=[32,64]"]).data)
    assert reader.temporal_ids(4, 4, 2) == [4 + o for o in frame_offsets(4, 2)]
    assert reader.temporal_ids(0, 2, 1) == [1]


def _grey(root, frame=2, side="image_2"):
    path = root / "sequences/00" / side / f"{frame:06d}.png"
    Image.open(path).convert("L").save(path)
    return path


def test_a_grey_image_is_refused_naming_its_frame(tmp_path):
    root = write_kitti(tmp_path / "ds")
    _grey(root, 2, "image_3")
    with pytest.raises(DatasetError, match="image_3/000002.png: image of frame 2 is greyscale"):
        open_sequence(root, "00", load_pipeline_config(None, ["data.target_size=[32,64]"]).data)


def test_convert_grey_repeats_the_channel(tmp_path):
    root = write_kitti(tmp_path / "ds")
    path = _grey(root, 2)
    data = load_pipeline_config(None, ["data.target_size=[32,64]", "data.convert_grey=true"]).data
    reader = open_sequence(root, "00", data)
    image = reader.read_image(2)
    assert image.shape == (32, 64, 3) and np.array_equal(image[..., 0], image[..., 2])
    box = reader.crop_box.as_tuple()
    expected = np.asarray(Image.open(path).convert("RGB").crop(box).resize((64, 32), Image.BILINEAR))
    assert np.array_equal(image, expected)


def test_a_four_channel_image_is_refused(tmp_path):
    root = write_kitti(tmp_path / "ds")
    path = root / "sequences/00/image_2/000001.png"
    Image.open(path).convert("RGBA").save(path)
    with pytest.raises(DatasetError, match="mode RGBA \\(4 channel"):
        open_sequence(
            root, "00", load_pipeline_config(None, ["data.target_size=[32,64]", "data.convert_grey=true"]).data
        )
