"""`datagen check`: the summary, every file decoded, and exit code 2 with a message naming the file on bad input."""

import numpy as np
import pytest
from helpers.fakes import write_kitti
from helpers.shard_fakes import fake_dataset
from PIL import Image

from datagen.cli import main


def test_check_prints_summary(tiny_kitti, capsys):
    assert main(["check", "--dataset", str(tiny_kitti), "--sequences", "00", "--set", "data.target_size=[32,64]"]) == 0
    out = capsys.readouterr().out
    assert "frames        4 (ids 0 .. 3)" in out
    assert "baseline 0.5000000 m" in out
    assert "target size   64 x 32" in out and "path length 3.00 m" in out


def test_check_real_kitti(kitti_example, capsys):
    assert main(["check", "--dataset", str(kitti_example), "--sequences", "07"]) == 0
    out = capsys.readouterr().out
    assert "fx 489.2307  fy 489.2307  cx 248.3112  cy 126.6926" in out
    assert "GT depth      3 of 4 frames" in out


def test_check_says_monocular(tmp_path, capsys):
    root = write_kitti(tmp_path / "m", stereo=False)
    assert main(["check", "--dataset", str(root), "--sequences", "00"]) == 0
    assert "monocular dataset" in capsys.readouterr().out


@pytest.mark.parametrize(
    "breakage, message",
    [
        (lambda r: (r / "poses/00.txt").write_text("1 0 0 0 0 1 0 0 0 0 1 0\n"), "needs line 4"),
        (lambda r: (r / "sequences/00/image_3/000001.png").unlink(), "right image missing"),
        (lambda r: (r / "sequences/00/calib.txt").write_text("P0: 1 0 0 0 0 1 0 0 0 0 1 0\n"), "no P2 line"),
    ],
)
def test_check_bad_input_exit_code_2(tiny_kitti, capsys, breakage, message):
    breakage(tiny_kitti)
    assert main(["check", "--dataset", str(tiny_kitti), "--sequences", "00"]) == 2
    assert message in capsys.readouterr().err


def test_check_bad_config_exit_code_2(tiny_kitti, capsys):
    assert main(["check", "--dataset", str(tiny_kitti), "--sequences", "00", "--set", "data.tarket_size=[1,2]"]) == 2
    assert "unknown key 'data.tarket_size'" in capsys.readouterr().err


def test_missing_required_options_are_a_usage_error(capsys):
    for name in ("build-masks", "evaluate"):
        with pytest.raises(SystemExit) as exc:
            main([name])  # their required options are missing: argparse's usage error
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert "the following arguments are required" in err


# ------------------------------------------------------- every file decoded (bit depth, channels)


def _check(root, *extra):
    return main(["check", "--dataset", str(root), "--sequences", "00", "--set", "data.target_size=[32,64]", *extra])


def test_check_says_what_it_decoded(tmp_path, capsys):
    root = fake_dataset(tmp_path, range(4), sparse=(1,), gt=(1, 2))
    assert _check(root) == 0
    out = capsys.readouterr().out
    assert "decoded       8 images (RGB), 3 depth PNGs (16-bit)" in out and "every file decodes" in out


def test_eight_bit_annotated_depth_is_refused(tmp_path, capsys):
    root = fake_dataset(tmp_path, range(4), gt=(1, 2))
    Image.fromarray(np.full((40, 100), 9, np.uint8)).save(root / "sequences/00/image_depth_annotated/000002.png")
    assert _check(root) == 2
    err = capsys.readouterr().err
    assert "image_depth_annotated/000002.png: depth PNG is 8-bit" in err and "16-bit" in err


@pytest.mark.parametrize(
    "target", ["image_2/000001.png", "image_3/000002.png", "image_depth_annotated/000002.png", "instances/000003.png"]
)
def test_truncated_files_are_refused_naming_the_file(tmp_path, capsys, target):
    root = fake_dataset(tmp_path, range(4), gt=(1, 2))
    folder = root / "sequences/00/instances"
    folder.mkdir()
    for f in range(4):
        Image.fromarray(np.full((40, 100), 1001, np.uint16)).save(folder / f"{f:06d}.png")
    path = root / "sequences/00" / target
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    assert _check(root, "--set", "instances.backend=files") == 2
    err = capsys.readouterr().err
    assert f"{target}: cannot" in err and "Traceback" not in err


def test_a_grey_image_is_an_error_naming_the_frame_unless_converted(tmp_path, capsys):
    root = write_kitti(tmp_path / "ds")
    path = root / "sequences/00/image_2/000002.png"
    Image.open(path).convert("L").save(path)
    assert _check(root) == 2
    assert "image_2/000002.png: image of frame 2 is greyscale" in capsys.readouterr().err
    assert _check(root, "--set", "data.convert_grey=true") == 0
    assert "RGB or grey (converted: data.convert_grey)" in capsys.readouterr().out


@pytest.mark.parametrize(
    "target, what", [("sequences/00/calib.txt", "calibration file"), ("poses/00.txt", "poses file")]
)
def test_undecodable_text_files_exit_2_naming_the_file(tiny_kitti, capsys, target, what):
    (tiny_kitti / target).write_bytes(bytes(np.random.default_rng(1).integers(0, 256, 2048, dtype=np.uint8)))
    assert main(["check", "--dataset", str(tiny_kitti), "--sequences", "00"]) == 2
    err = capsys.readouterr().err
    assert f"{target}: {what} is not UTF-8 text" in err and "Traceback" not in err


def test_undecodable_times_file_of_the_custom_layout_exits_2(tmp_path, capsys):
    seq = tmp_path / "ds/sequences/s1"
    (seq / "left").mkdir(parents=True)
    for i in range(3):
        Image.fromarray(np.zeros((40, 100, 3), np.uint8)).save(seq / "left" / f"{i:06d}.png")
    (seq / "camera.yaml").write_text("fx: 100\nfy: 100\ncx: 50\ncy: 20\n")
    (seq / "poses.txt").write_text("".join(f"{0.1 * i} 0 0 {i} 0 0 0 1\n" for i in range(3)))  # TUM: needs times
    (seq / "times.txt").write_bytes(b"\xff\xfe\x00garbage")
    args = ["check", "--dataset", str(tmp_path / "ds"), "--sequences", "s1", "--set", "data.layout=custom"]
    assert main(args) == 2
    assert "sequences/s1/times.txt: times file is not UTF-8 text" in capsys.readouterr().err


@pytest.mark.parametrize("name", ["../ds", "/tmp", "00/../00"])
def test_a_sequence_name_that_is_a_path_exits_2(tiny_kitti, capsys, name):
    assert main(["check", "--dataset", str(tiny_kitti / "sequences"), "--sequences", name]) == 2
    assert "is not a plain folder name" in capsys.readouterr().err
