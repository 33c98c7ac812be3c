"""datagen.readers.names: sequence names are plain folder names, checked before any file is read."""

import pytest
from helpers.fakes import write_kitti

from datagen.config import load_pipeline_config
from datagen.errors import DatasetError
from datagen.readers import open_sequence, open_sequences
from datagen.readers.names import check_sequence_name


@pytest.mark.parametrize("name", ["00", "07", "my-drive_2", "2011_09_26"])
def test_plain_names_pass(name):
    assert check_sequence_name(name) == name


@pytest.mark.parametrize("name", ["", ".", "..", "../x", "../../etc", "a/b", "/abs", "/", "x\x00y"])
def test_other_names_are_refused(name):
    with pytest.raises(DatasetError, match="not a plain folder name"):
        check_sequence_name(name)


def test_readers_refuse_a_path_before_reading_anything(tmp_path):
    outside = write_kitti(tmp_path / "outside")  # a real sequence, reachable as ../outside/sequences/00
    root = tmp_path / "ds"
    (root / "sequences").mkdir(parents=True)
    data = load_pipeline_config(None, ["data.target_size=[32,64]"]).data
    name = "../../outside/sequences/00"
    assert (root / "sequences" / name).is_dir()
    with pytest.raises(DatasetError, match="not a plain folder name"):
        open_sequence(root, name, data)
    with pytest.raises(DatasetError, match="not a plain folder name"):
        open_sequences(outside, ["00", "/x"], data)  # every name first: 00 is not even opened


def test_a_name_that_is_not_utf8_is_refused():
    name = b"0\xff".decode("utf-8", "surrogateescape")  # how Python lists such a folder (PEP 383)
    with pytest.raises(DatasetError) as err:
        check_sequence_name(name)
    assert str(err.value) == "sequence name b'0\\xff' is not valid UTF-8"
