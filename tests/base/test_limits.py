"""base.limits and its uses: config files over 1 MiB refused unread, image sizes bounded, named in the error."""

from __future__ import annotations

import time
from dataclasses import dataclass

import pytest

from base import load_config, setting
from base.config import ConfigError
from base.limits import IMAGE_SIDE_MULTIPLE, MAX_CONFIG_BYTES, MAX_IMAGE_SIDE, image_size_problem

DEV_ZERO_S = 1.0  # the bound: ``--config /dev/zero`` exits 2 within a second


@dataclass(frozen=True)
class Tiny:
    """A one-key schema."""

    size: int = setting(1, "a number")


def test_the_limits_are_the_documented_ones():
    assert (MAX_CONFIG_BYTES, MAX_IMAGE_SIDE, IMAGE_SIDE_MULTIPLE) == (1 << 20, 8192, 32)


@pytest.mark.parametrize(
    "size, problem",
    [
        ((256, 512), None),
        ((8192, 8192), None),
        ((32, 32), None),
        ((100000, 200000), "each side must be at most 8192 px (the image size limit), got [100000, 200000]"),
        ((8224, 512), "each side must be at most 8192 px (the image size limit), got [8224, 512]"),
        ((250, 512), "must be positive multiples of 32, got [250, 512]"),
        ((0, 512), "must be positive multiples of 32, got [0, 512]"),
        ((-32, 512), "must be positive multiples of 32, got [-32, 512]"),
        ((256,), "expected [H, W], two whole numbers of pixels, got [256]"),
        ((256.0, 512), "expected [H, W], two whole numbers of pixels, got [256.0, 512]"),
    ],
)
def test_image_size_problem(size, problem):
    assert image_size_problem(size) == problem


def test_a_config_file_over_1_mib_is_refused(tmp_path):
    at_limit = tmp_path / "at.yaml"
    at_limit.write_bytes(b"size: 3\n" + b"#" * (MAX_CONFIG_BYTES - 9) + b"\n")
    assert at_limit.stat().st_size == MAX_CONFIG_BYTES
    assert load_config(Tiny, at_limit).size == 3
    over = tmp_path / "over.yaml"
    over.write_bytes(at_limit.read_bytes() + b"\n")
    with pytest.raises(ConfigError) as err:
        load_config(Tiny, over)
    assert str(err.value) == f"{over}: larger than the config file limit of 1024 KiB (1048576 bytes): not a config file"


def test_dev_zero_is_refused_at_once():
    started = time.monotonic()
    with pytest.raises(ConfigError, match="larger than the config file limit"):
        load_config(Tiny, "/dev/zero")
    assert time.monotonic() - started < DEV_ZERO_S


def test_a_config_file_that_is_not_utf8_is_refused(tmp_path):
    path = tmp_path / "latin1.yaml"
    path.write_bytes(b"size: 3 # caf\xe9\n")
    with pytest.raises(ConfigError) as err:
        load_config(Tiny, path)
    assert str(err.value) == f"{path}: not UTF-8 text (byte 13): not a config file"
