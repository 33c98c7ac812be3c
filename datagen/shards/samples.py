"""Which keyframes are training samples, and one sample's arrays from the readers.

A keyframe is a sample only when all its temporal frames exist (as the
official loader). A sample's arrays are exactly what the readers return:
uint8 pixels at the target size (stored channel-first, ``(V, 3, H, W)``),
float32 poses and intrinsics, inverse-depth targets.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Optional, Sequence

import numpy as np

from datagen.readers import SequenceReader
from datagen.shards.layout import ShardLayout
from datagen.shards.masks import read_sample_mask
from monorec import image_crc32
from monorec import shard_format as contract


@dataclass(frozen=True)
class SampleKey:
    """One training sample: a keyframe of a sequence."""

    sequence: str
    frame_id: int


def sample_keyframes(reader: SequenceReader, frame_count: int, dilation: int) -> list[int]:
    """Frame ids of ``reader`` whose ``frame_count`` temporal frames all exist."""
    return [f for f in reader.frame_ids if len(reader.temporal_ids(f, frame_count, dilation)) == frame_count]


def plan_samples(readers: Sequence[SequenceReader], frame_count: int, dilation: int) -> list[SampleKey]:
    """All samples, by sequence (in the given order) then frame id."""
    return [SampleKey(r.name, f) for r in readers for f in sample_keyframes(r, frame_count, dilation)]


def sample_inputs(reader: SequenceReader, frame_id: int, layout: ShardLayout) -> list[Path]:
    """The source files one sample is made of (for the shard's input fingerprint)."""
    src = reader.source
    paths = [src.left[frame_id]] + [src.left[frame_id + o] for o in layout.frame_offsets]
    if layout.stereo:
        paths.append(src.right[frame_id])
    for table in (src.sparse_depth, src.gt_depth):
        if frame_id in table:
            paths.append(table[frame_id])
    return paths


def build_sample(
    reader: SequenceReader,
    frame_id: int,
    layout: ShardLayout,
    sequence_index: int,
    masks_root: Optional[Path] = None,
    moving_flags: Optional[Mapping[int, bool]] = None,
) -> dict[str, np.ndarray]:
    """The arrays of one sample, cast to the layout's dtypes.

    Args:
        reader: the keyframe's sequence.
        frame_id: the keyframe.
        layout: which datasets exist (views, depth targets, masks).
        sequence_index: position of the sequence in the build's sequence list.
        masks_root: the mask folder; required when ``layout.masks``.
        moving_flags: ``index_mask.json`` of the sequence; None derives the
            flag from the mask (non-empty = moving).

    Returns:
        ``name -> array`` for every dataset of :meth:`ShardLayout.sample_shapes`,
        without the leading sample axis.
    """
    key = reader.read_frame(frame_id, stereo=layout.stereo, depth=True)
    images = [key.image] + [reader.read_image(frame_id + o) for o in layout.frame_offsets]
    poses = [key.pose] + [reader.pose(frame_id + o) for o in layout.frame_offsets]
    if layout.stereo:
        images.append(key.stereo_image)
        poses.append(key.stereo_pose)
    h, w = layout.target_hw
    arrays: dict[str, np.ndarray] = {
        contract.IMAGES: np.stack(images).transpose(0, 3, 1, 2),  # (V, H, W, 3) -> (V, 3, H, W)
        contract.POSES: np.stack(poses),
        contract.INTRINSICS: key.intrinsics,
        contract.FRAME_ID: np.asarray(frame_id),
        contract.SEQUENCE_INDEX: np.asarray(sequence_index),
        contract.HAS_SPARSE: np.asarray(key.sparse_inv_depth is not None),
        contract.HAS_GT: np.asarray(key.gt_inv_depth is not None),
    }
    zeros = np.zeros((h, w), np.float32)
    if layout.sparse_depth:
        arrays[contract.SPARSE_DEPTH] = key.sparse_inv_depth if key.sparse_inv_depth is not None else zeros
    if layout.gt_depth:
        arrays[contract.GT_DEPTH] = key.gt_inv_depth if key.gt_inv_depth is not None else zeros
    if layout.masks:
        if masks_root is None:
            raise ValueError("the layout stores masks but no mask folder was given")
        mask = read_sample_mask(masks_root, reader.name, frame_id, layout.target_hw)
        pixels = int(mask.sum())
        arrays[contract.MVOBJ_MASK] = mask
        moving = moving_flags.get(frame_id, pixels > 0) if moving_flags is not None else pixels > 0
    else:
        pixels, moving = 0, False
    if layout.ignore:
        if masks_root is None:
            raise ValueError("the layout stores ignore masks but no mask folder was given")
        arrays[contract.MVOBJ_IGNORE] = read_sample_mask(
            masks_root, reader.name, frame_id, layout.target_hw, ignore=True
        )
    arrays[contract.MOVING_PIXELS] = np.asarray(pixels)
    arrays[contract.MOVING] = np.asarray(moving)
    return cast_to_layout(arrays, layout)


def cast_to_layout(arrays: Mapping[str, np.ndarray], layout: ShardLayout) -> dict[str, np.ndarray]:
    """Cast to the stored dtypes and check shapes (a reader bug must not reach a shard).

    ``image_crc32`` (when the layout has it) is computed here from the cast images.
    """
    out = {}
    for name, (shape, dtype) in layout.sample_shapes().items():
        if name == contract.IMAGE_CRC32:
            out[name] = np.asarray(image_crc32(out[contract.IMAGES]), dtype=dtype)
            continue
        arr = np.array(arrays[name], dtype=dtype, order="C")  # not ascontiguousarray: it makes 0-d arrays 1-d
        if arr.shape != shape:
            raise ValueError(f"sample array {name} has shape {arr.shape}, the layout says {shape}")
        out[name] = arr
    return out
