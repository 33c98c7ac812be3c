"""Files of a synthetic sequence: KITTI Odometry layout plus ground truth.

Layout (see docs/synthetic.md, ground-truth format version ``GT_VERSION``)::

    OUT/sequences/<seq>/image_2/<frame:06d>.png              left RGB
    OUT/sequences/<seq>/image_3/<frame:06d>.png              right RGB
    OUT/sequences/<seq>/calib.txt, times.txt
    OUT/poses/<seq>.txt
    OUT/sequences/<seq>/image_depth_annotated/<frame:06d>.png  uint16 depth*256
    OUT/sequences/<seq>/image_depth_sparse/<frame:06d>.png     uint16 DVSO
    OUT/sequences/<seq>/instances/<frame:06d>.png            uint16 class*1000+id
    OUT/gt/<seq>/moving/<frame:06d>.npy                      bool moving pixels
    OUT/gt/<seq>/instances.json                              instance table

Every file is written to a temporary name in its folder and then renamed, so
an interrupted run never leaves a partial file under a final name.
"""

from __future__ import annotations

import io
import re
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from base import TEMP_FILE, write_bytes_atomic, write_json_atomic
from datagen.synth.params import INSTANCE_CLASS_FACTOR

#: Version of the ground-truth layout (moving masks, instances.json).
GT_VERSION = 1
#: ``format`` field of instances.json.
GT_FORMAT = "monorec-datagen-gt"
#: PNG compression (zlib level); any level decodes to the same pixels.
_PNG_COMPRESSION = 3
_FRAME_FILE = re.compile(r"^(\d{6})\.(png|npy)$")


@dataclass(frozen=True)
class SequencePaths:
    """Paths of one sequence under an output root."""

    root: Path
    sequence: str

    @property
    def sequence_dir(self) -> Path:
        """``<root>/sequences/<seq>``."""
        return self.root / "sequences" / self.sequence

    @property
    def left(self) -> Path:
        """Folder of the left colour images (KITTI ``image_2``)."""
        return self.sequence_dir / "image_2"

    @property
    def right(self) -> Path:
        """Folder of the right colour images (KITTI ``image_3``)."""
        return self.sequence_dir / "image_3"

    @property
    def depth(self) -> Path:
        """Folder of the dense GT depth PNGs (KITTI encoding, depth * 256)."""
        return self.sequence_dir / "image_depth_annotated"

    @property
    def sparse(self) -> Path:
        """Folder of the sparse depth PNGs (DVSO encoding)."""
        return self.sequence_dir / "image_depth_sparse"

    @property
    def instances(self) -> Path:
        """Folder of the instance PNGs (class_id * 1000 + instance_id)."""
        return self.sequence_dir / "instances"

    @property
    def calib(self) -> Path:
        """The sequence's ``calib.txt`` (KITTI projection matrices)."""
        return self.sequence_dir / "calib.txt"

    @property
    def times(self) -> Path:
        """The sequence's ``times.txt`` (one timestamp per frame, seconds)."""
        return self.sequence_dir / "times.txt"

    @property
    def poses(self) -> Path:
        """``<root>/poses/<seq>.txt``: camera-to-world poses of the left camera (KITTI format)."""
        return self.root / "poses" / f"{self.sequence}.txt"

    @property
    def gt_dir(self) -> Path:
        """``<root>/gt/<seq>``: the ground truth beyond the KITTI layout."""
        return self.root / "gt" / self.sequence

    @property
    def moving(self) -> Path:
        """Folder of the GT moving-object masks (one .npy per frame)."""
        return self.gt_dir / "moving"

    @property
    def instances_json(self) -> Path:
        """``instances.json``: every visible instance with its class, motion and hard cases."""
        return self.gt_dir / "instances.json"

    def frame_folders(self) -> tuple[Path, ...]:
        """The folders that hold one file per frame."""
        return (self.left, self.right, self.depth, self.sparse, self.instances, self.moving)


def frame_name(frame: int, ext: str) -> str:
    """``000042.png`` style file name of a frame."""
    return f"{frame:06d}.{ext}"


def write_png(path: Path, image: np.ndarray) -> None:
    """Write a PNG: (H, W, 3) uint8 RGB or (H, W) uint8/uint16 grey."""
    data = image[..., ::-1] if image.ndim == 3 else image  # OpenCV wants BGR
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(data), [cv2.IMWRITE_PNG_COMPRESSION, _PNG_COMPRESSION])
    if not ok:
        raise OSError(f"could not encode {path}")
    write_bytes_atomic(path, buf.tobytes())


def write_npy(path: Path, array: np.ndarray) -> None:
    """Write ``array`` as a .npy file (no pickle), atomically."""
    buf = io.BytesIO()
    np.save(buf, array, allow_pickle=False)
    write_bytes_atomic(path, buf.getvalue())


def write_json(path: Path, obj) -> None:
    """Write ``obj`` as indented JSON with a trailing newline, atomically."""
    write_json_atomic(path, obj, indent=1)


def remove_stale(paths: SequencePaths, frames: int) -> None:
    """Delete frame files of an earlier, longer run and orphaned temp files.

    Only names this writer produces (``NNNNNN.png`` / ``NNNNNN.npy`` with an id
    >= ``frames``, and hidden temporary files, :data:`base.files.TEMP_FILE`) in its own folders are
    touched.
    """
    for folder in paths.frame_folders():
        if not folder.is_dir():
            continue
        for entry in folder.iterdir():
            match = _FRAME_FILE.match(entry.name)
            if (match and int(match.group(1)) >= frames) or TEMP_FILE.match(entry.name):
                entry.unlink()


# --- Encodings ------------------------------------------------------------------


def instance_value(class_id: int, track_id: int) -> int:
    """KITTI-MOTS pixel value of an instance."""
    return class_id * INSTANCE_CLASS_FACTOR + track_id
