"""Files instances backend: decoding, class map, ignore label, min_pixels, reader crop."""

import numpy as np
import pytest
from helpers.fakes import write_kitti
from PIL import Image

from datagen.config import DataConfig, load_pipeline_config
from datagen.errors import DatasetError
from datagen.readers import open_sequence
from datagen.stages.instances_files import FileInstances, decode_instances

KITTI_MOTS = {1: "car", 2: "pedestrian"}


def test_decode_classes_ids_and_ignore():
    labels = np.zeros((10, 12), np.int64)
    labels[0:3, 0:3] = 1002  # car 2
    labels[5:9, 5:9] = 2001  # pedestrian 1
    labels[0:2, 8:12] = 1001  # car 1
    labels[9, :] = 10000  # KITTI-MOTS ignore region
    labels[3, 0] = 3001  # class not in the map
    inst = decode_instances(labels, KITTI_MOTS)
    assert inst.ids.tolist() == [1001, 1002, 2001]
    assert inst.classes == ("car", "car", "pedestrian")
    assert inst.masks.shape == (3, 10, 12) and inst.masks.dtype == bool
    assert inst.masks.sum(axis=(1, 2)).tolist() == [8, 9, 16]
    assert np.array_equal(inst.masks[2], labels == 2001)
    assert inst.scores.dtype == np.float32 and np.all(inst.scores == 1.0)


def test_min_pixels_and_empty():
    labels = np.zeros((4, 4), np.int64)
    labels[0, 0] = 1001
    labels[1:, 1:] = 1002
    assert decode_instances(labels, KITTI_MOTS, min_pixels=2).ids.tolist() == [1002]
    empty = decode_instances(np.zeros((4, 5), np.int64), KITTI_MOTS)
    assert len(empty) == 0 and empty.masks.shape == (0, 4, 5)
    assert len(decode_instances(np.full((4, 4), 10000), KITTI_MOTS)) == 0
    with pytest.raises(ValueError, match="integer"):
        decode_instances(np.zeros((4, 4), np.float32), KITTI_MOTS)


def test_custom_class_map():
    labels = np.array([[1001, 2001], [7003, 0]])
    inst = decode_instances(labels, {7: "truck", 2: "person"})
    assert inst.classes == ("person", "truck") and inst.ids.tolist() == [2001, 7003]


def write_instance_pngs(root, frames, size=(40, 100)):
    folder = root / "sequences" / "00" / "instances"
    folder.mkdir(parents=True, exist_ok=True)
    out = {}
    for f in frames:
        labels = np.zeros(size, np.uint16)
        labels[10:30, 5:15] = 1001  # mostly in the cropped-away left band (columns < 10)
        labels[5:35, 40:70] = 1000 + 2 + f  # inside the crop
        labels[0:4, 50:52] = 2001  # 8 source pixels
        Image.fromarray(labels).save(folder / f"{f:06d}.png")
        out[f] = labels
    return out


def test_with_reader(tmp_path):
    root = write_kitti(tmp_path / "ds", frames=(0, 1, 2))
    write_instance_pngs(root, [0, 1])
    reader = open_sequence(root, "00", DataConfig(target_size=(32, 64)))
    cfg = load_pipeline_config(overrides=["instances.backend=files", "instances.min_pixels=3"])
    stage = FileInstances.from_reader(reader, cfg.instances)
    assert stage.missing_frames(reader.frame_ids) == [2]
    with pytest.raises(DatasetError, match=r"000002\.png: instance PNG missing for 1 frame"):
        stage.check(reader.frame_ids)
    inst = stage(1)
    assert inst.masks.shape[1:] == reader.target_hw == (32, 64)
    # Crop box (10, 0, 90, 40), scale 0.8: instance 1001 lost its columns 5..9.
    car = inst.masks[list(inst.ids).index(1003)]
    rows, cols = np.nonzero(car)
    assert (rows.min(), rows.max(), cols.min(), cols.max()) == (4, 27, 24, 47)
    assert 1001 in inst.ids  # columns 10..14 of it survive the crop
    assert inst.classes[list(inst.ids).index(2001)] == "pedestrian"
    with pytest.raises(DatasetError, match="000002.png: instance PNG not found"):
        stage(2)


def test_min_pixels_at_target_size(tmp_path):
    root = write_kitti(tmp_path / "ds", frames=(0,))
    write_instance_pngs(root, [0])
    reader = open_sequence(root, "00", DataConfig(target_size=(32, 64)))
    big = FileInstances.from_reader(reader, load_pipeline_config(overrides=["instances.min_pixels=10"]).instances)
    small = FileInstances.from_reader(reader, load_pipeline_config().instances)
    assert 2001 in small(0).ids and 2001 not in big(0).ids


def test_wrong_png_size(tmp_path):
    root = write_kitti(tmp_path / "ds", frames=(0,))
    write_instance_pngs(root, [0], size=(20, 50))
    reader = open_sequence(root, "00", DataConfig(target_size=(32, 64)))
    stage = FileInstances.from_reader(reader, load_pipeline_config().instances)
    with pytest.raises(DatasetError, match="instance PNG is 50x20, the sequence's images are 100x40"):
        stage(0)


def test_bincount_and_sort_give_the_same_instances(monkeypatch):
    # 16-bit labels are counted with np.bincount, others with np.unique's sort: one result.
    import datagen.stages.instances_files as files

    rng = np.random.default_rng(3)
    labels = rng.choice([0, 1001, 1002, 2001, 10000, 3001], size=(12, 20)).astype(np.int64)
    counted = decode_instances(labels, KITTI_MOTS, min_pixels=2)
    monkeypatch.setattr(files, "BINCOUNT_LIMIT", 0)
    sorted_ = decode_instances(labels, KITTI_MOTS, min_pixels=2)
    assert counted.ids.tolist() == sorted_.ids.tolist() == [1001, 1002, 2001]
    assert counted.classes == sorted_.classes
    np.testing.assert_array_equal(counted.masks, sorted_.masks)
    np.testing.assert_array_equal(counted.masks[1], labels == 1002)
