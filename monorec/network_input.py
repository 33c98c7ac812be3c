"""The network's image format, from uint8 pixels: :func:`to_network` and the official colour jitter.

The network takes float32 ``uint8 / 255 - 0.5`` in [-0.5, 0.5] (docs/design.md).
:class:`monorec.data.ShardDataset` can hand out the images as uint8
(``images="uint8"``: 4x fewer bytes between DataLoader workers and the
trainer, and to the GPU); :func:`to_network` then converts a batch where it
is, bit-equal to the float images ``ShardDataset(images="float")`` returns.

Bit-equality on every device: on the CPU both paths run the same torch ops
(:func:`uint8_to_float`); elsewhere (CUDA divides by a scalar as a
multiplication by its reciprocal, which can differ in the last bit) the
pixels index a 256-entry table computed by those CPU ops. The colour jitter
runs on the uint8 images inside the dataset, before either conversion, so
both paths see the same jittered pixels.
"""

from __future__ import annotations

from typing import Any, Mapping, Optional

import torch

# Official normalisation of images: uint8 / 255 - 0.5 in [-0.5, 0.5].
PIXEL_SCALE = 255.0
PIXEL_SHIFT = 0.5
PIXEL_LEVELS = 256
# Elements converted per block: 1 MB of float32 stays in the L2 cache between the three passes
# (cast, divide, shift), so a batch streams through main memory once (benchmarks/shards.py).
CONVERT_BLOCK = 1 << 18
# Official colour augmentation (ColorJitterMulti in the official loader).
COLOR_JITTER = {"brightness": 0.2, "contrast": 0.2, "saturation": 0.2, "hue": 0.1}
# Image keys of a sample dict (``frames`` is a list of images).
IMAGE_KEYS = ("keyframe", "frames", "stereoframe")

_tables: dict[torch.device, torch.Tensor] = {}


def uint8_to_float(images: torch.Tensor, out: Optional[torch.Tensor] = None) -> torch.Tensor:
    """uint8 pixels -> float32 ``x / 255 - 0.5`` on the CPU: a cast, then the division and shift in place.

    The three passes run block by block over the flattened tensor
    (``CONVERT_BLOCK`` elements), so each block is still in the cache for
    the next pass; every element gets exactly the same operations.

    Args:
        images: uint8 tensor of any shape and layout, e.g. (V, 3, H, W) or (B, 3, H, W).
        out: contiguous float32 tensor of the same shape to write into
            (e.g. a batch slot of :class:`monorec.shard_loader.ShardLoader`);
            None = a new one.

    Returns:
        ``out``, or a new contiguous float32 tensor of the same shape.
    """
    if out is None:
        out = torch.empty(images.shape, dtype=torch.float32, device=images.device)
    elif out.shape != images.shape or out.dtype != torch.float32 or not out.is_contiguous():
        raise ValueError(f"out must be a contiguous float32 tensor of shape {tuple(images.shape)}")
    flat_out, flat_in = out.view(-1), images.reshape(-1)
    for start in range(0, flat_in.numel(), CONVERT_BLOCK):  # cache blocks, not pixels or samples
        block = flat_out[start : start + CONVERT_BLOCK]
        block.copy_(flat_in[start : start + CONVERT_BLOCK]).div_(PIXEL_SCALE).sub_(PIXEL_SHIFT)
    return out


def pixel_table(device: torch.device | str = "cpu") -> torch.Tensor:
    """(256,) float32: the network value of every uint8 level, computed on the CPU, on ``device``."""
    device = torch.device(device)
    table = _tables.get(device)
    if table is None:
        table = uint8_to_float(torch.arange(PIXEL_LEVELS, dtype=torch.uint8)).to(device)
        _tables[device] = table
    return table


def images_to_network(images: torch.Tensor, use_table: Optional[bool] = None) -> torch.Tensor:
    """uint8 images -> the network's float32, on their device; float32 input is returned unchanged.

    Args:
        images: (..., 3, H, W) uint8 (or already float32).
        use_table: index the CPU-computed table instead of dividing (default:
            on every device but the CPU); both give the same bits.

    Raises:
        TypeError: a dtype that is neither uint8 nor float32.
    """
    if images.dtype == torch.float32:
        return images
    if images.dtype != torch.uint8:
        raise TypeError(f"images must be uint8 or float32, got {images.dtype}")
    if use_table is None:
        use_table = images.device.type != "cpu"
    if not use_table:
        return uint8_to_float(images)
    return pixel_table(images.device)[images.to(torch.int32)]


def to_network(sample: Mapping[str, Any]) -> dict[str, Any]:
    """A sample or batch with uint8 images turned into the network's float32 images.

    ``keyframe``, every tensor of ``frames`` and ``stereoframe`` become float32
    ``x / 255 - 0.5`` on the device they are on; every other entry is passed
    through. The result is bit-equal to what ``ShardDataset(images="float")``
    gives for the same samples (colour jitter included: it ran on the uint8
    pixels). Float images are left as they are, so the call is idempotent.

    Args:
        sample: a dict as :class:`monorec.data.ShardDataset` returns, single
            ``(3, H, W)`` or batched ``(B, 3, H, W)``.

    Returns:
        A new dict (the input is not modified).
    """
    out = dict(sample)
    for key in IMAGE_KEYS:
        value = out.get(key)
        if value is None:
            continue
        if isinstance(value, (list, tuple)):
            out[key] = type(value)(images_to_network(v) for v in value)
        else:
            out[key] = images_to_network(value)
    return out


class SampleColorJitter:
    """The official colour jitter: one random draw per sample, applied to all its uint8 images.

    torchvision's ``ColorJitter`` (brightness, contrast and saturation 0.2,
    hue 0.1) on the uint8 tensors, as the official loader jitters its PIL
    images: the result is uint8 again, so the uint8 and float paths share it.
    Draws come from torch's global generator (seeded per sample by ShardLoader, per worker by a DataLoader).
    """

    def __init__(self) -> None:
        from torchvision.transforms import ColorJitter as TorchvisionJitter

        self.jitter = TorchvisionJitter(**COLOR_JITTER)

    def __call__(self, images: torch.Tensor) -> torch.Tensor:
        """(V, 3, H, W) uint8 -> (V, 3, H, W) uint8, the same draw for every view."""
        import torchvision.transforms.functional as TF

        j = self.jitter
        order, b, c, s, h = j.get_params(j.brightness, j.contrast, j.saturation, j.hue)
        ops = {
            0: (TF.adjust_brightness, b),
            1: (TF.adjust_contrast, c),
            2: (TF.adjust_saturation, s),
            3: (TF.adjust_hue, h),
        }
        out = images
        for k in order.tolist():
            fn, value = ops[k]
            if value is not None:
                out = fn(out, value)
        return out
