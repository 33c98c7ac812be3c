"""datagen.readers.image_modes: RGB colour images (grey only with convert_grey), 16-bit depth PNGs."""

from pathlib import Path

import pytest

from datagen.errors import DatasetError
from datagen.readers.image_modes import check_colour_mode, check_sixteen_bit_mode

P = Path("image_2/000003.png")


def test_rgb_passes_and_grey_needs_the_switch():
    check_colour_mode("RGB", P, 3, convert_grey=False)
    check_colour_mode("L", P, 3, convert_grey=True)
    with pytest.raises(DatasetError, match="000003.png: image of frame 3 is greyscale .* data.convert_grey: true"):
        check_colour_mode("L", P, 3, convert_grey=False)


@pytest.mark.parametrize("mode, channels", [("RGBA", "4 channel"), ("LA", "2 channel"), ("I;16", "1 channel")])
def test_other_modes_are_refused_with_their_channels(mode, channels):
    with pytest.raises(DatasetError, match=f"mode {mode} \\({channels}"):
        check_colour_mode(mode, P, 3, convert_grey=True)


def test_sixteen_bit_modes():
    for mode in ("I;16", "I;16B", "I;16L", "I"):
        check_sixteen_bit_mode(mode, P, "depth PNG")
    with pytest.raises(DatasetError, match="depth PNG is 8-bit"):
        check_sixteen_bit_mode("L", P, "depth PNG")
    with pytest.raises(DatasetError, match="instance PNG is mode RGB"):
        check_sixteen_bit_mode("RGB", P, "instance PNG")
