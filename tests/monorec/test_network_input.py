"""monorec.network_input: uint8 images to the network's float32, the same bits on every path and device."""

from __future__ import annotations

import pytest
import torch

from monorec.network_input import CONVERT_BLOCK, images_to_network, pixel_table, to_network, uint8_to_float

LEVELS = torch.arange(256, dtype=torch.uint8)


def test_every_level_is_the_official_value():
    official = torch.tensor([v / 255.0 - 0.5 for v in range(256)], dtype=torch.float64).float()
    assert torch.equal(uint8_to_float(LEVELS), LEVELS.float() / 255 - 0.5)
    assert torch.allclose(uint8_to_float(LEVELS), official, atol=1e-7, rtol=0)
    assert torch.equal(pixel_table(), uint8_to_float(LEVELS))


def test_table_and_arithmetic_paths_give_the_same_bits():
    x = torch.randint(0, 256, (2, 3, 8, 16), dtype=torch.uint8, generator=torch.Generator().manual_seed(0))
    by_table, by_ops = images_to_network(x, use_table=True), images_to_network(x, use_table=False)
    assert by_table.dtype == by_ops.dtype == torch.float32 and by_table.shape == x.shape
    assert torch.equal(by_table, by_ops)
    strided = x.permute(0, 1, 3, 2)  # any layout in, a contiguous float32 out
    assert torch.equal(images_to_network(strided), x.float().permute(0, 1, 3, 2) / 255 - 0.5)


def test_blocks_cover_every_element():
    n = int(CONVERT_BLOCK * 2.5)  # two whole blocks and a part
    x = torch.randint(0, 256, (n,), dtype=torch.uint8, generator=torch.Generator().manual_seed(1))
    assert torch.equal(uint8_to_float(x.view(5, -1)).view(-1), x.float() / 255 - 0.5)


def test_to_network_converts_the_images_only_and_is_idempotent():
    x = torch.randint(0, 256, (2, 3, 4, 8), dtype=torch.uint8)
    pose = torch.eye(4).expand(2, 4, 4)
    batch = {"keyframe": x, "frames": [x, x.flip(-1)], "stereoframe": x, "keyframe_pose": pose, "image_id": x[:, 0, 0]}
    out = to_network(batch)
    assert batch["keyframe"].dtype == torch.uint8  # the input is not modified
    assert all(t.dtype == torch.float32 for t in (out["keyframe"], out["stereoframe"], *out["frames"]))
    assert torch.equal(out["frames"][1], uint8_to_float(x.flip(-1)))
    assert out["keyframe_pose"] is pose and out["image_id"] is batch["image_id"]
    again = to_network(out)
    assert again["keyframe"] is out["keyframe"]
    with pytest.raises(TypeError, match="uint8 or float32"):
        images_to_network(x.to(torch.int16))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_cuda_gives_the_cpu_bits():
    x = torch.randint(0, 256, (4, 3, 64, 128), dtype=torch.uint8)
    assert torch.equal(images_to_network(x.cuda()).cpu(), images_to_network(x))
