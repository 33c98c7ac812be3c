"""What a reader returns: frames at the target size, and a sequence's metadata.

Layout-specific code (:mod:`datagen.readers.kitti`, :mod:`datagen.readers.custom`,
:mod:`datagen.readers.tum_rgbd`, :mod:`datagen.readers.tum_mono`) finds the
files and builds a :class:`SequenceSource`; :class:`SequenceReader` turns it
into :class:`Frame` objects exactly as the official loader would.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Optional

import numpy as np
from PIL import Image

from datagen.errors import DatasetError
from datagen.readers.calibration import Calibration
from datagen.readers.crop_resize import CropBox, compute_crop_box, crop_resize_image, target_intrinsics
from datagen.readers.depth_targets import dvso_inverse_depth, lidar_inverse_depth, tum_inverse_depth
from datagen.readers.image_cache import ImageCache
from datagen.readers.image_modes import DECODE_ERRORS, check_colour_mode
from datagen.readers.poses import path_length
from monorec import frame_offsets

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")


@dataclass(frozen=True)
class Frame:
    """One frame at the target size.

    Attributes:
        sequence: sequence name.
        frame_id: frame number (from the image file name).
        image: (H, W, 3) uint8 RGB, left camera.
        pose: (4, 4) float32 camera-to-world of the left camera.
        intrinsics: (4, 4) float32, pixels of the target image.
        stereo_image: (H, W, 3) uint8 RGB of the right camera, or None.
        stereo_transform: (4, 4) float32 S with the right camera's pose
            ``pose @ S`` (identity but S[0, 3] = baseline, metres), or None.
        sparse_inv_depth: (H, W) float32 DVSO inverse depth (1/m, 0 = unknown) or None.
        gt_inv_depth: (H, W) float32 annotated/GT inverse depth (1/m, 0 = unknown) or None.
    """

    sequence: str
    frame_id: int
    image: np.ndarray
    pose: np.ndarray
    intrinsics: np.ndarray
    stereo_image: Optional[np.ndarray] = None
    stereo_transform: Optional[np.ndarray] = None
    sparse_inv_depth: Optional[np.ndarray] = None
    gt_inv_depth: Optional[np.ndarray] = None

    @property
    def stereo_pose(self) -> np.ndarray:
        """(4, 4) float32 camera-to-world of the right camera."""
        if self.stereo_transform is None:
            raise ValueError(f"frame {self.frame_id} of sequence {self.sequence} has no stereo frame")
        return (self.pose @ self.stereo_transform).astype(np.float32)


@dataclass(frozen=True)
class SequenceSource:
    """The files of one sequence, found and checked by a layout reader.

    Attributes:
        name: sequence name.
        root: the sequence folder.
        left, right: frame id -> image path; ``right`` is empty for a monocular sequence.
        poses: frame id -> (4, 4) float64 camera-to-world.
        poses_path: the file the poses came from.
        calibration: source-image intrinsics and baseline.
        source_hw: (H_src, W_src) of every image.
        sparse_depth, gt_depth: frame id -> PNG path (possibly empty).
        layout: 'kitti', 'custom', 'tum-rgbd' or 'tum-mono'.
        metadata_files: every file the poses and the calibration were read
            from (poses, calib.txt / camera.yaml, a times file), for cache
            fingerprints.
        gt_depth_units: metres per value of a ``gt_depth`` PNG holding depth
            (TUM RGB-D: 1.035 / 5000, registered to the colour images); None:
            the KITTI annotated encoding (depth * 256).
        grey_images: the layout's images may be grey (TUM-Mono); they are
            repeated to 3 channels, whatever ``data.convert_grey`` says.
        response: (256,) uint8 lookup every image pixel goes through after
            the crop and resize (TUM-Mono: the inverse of ``pcalib.txt``), or None.
        notes: what ``datagen check`` should say about the sequence beside
            its figures (frames left out and why, units).
    """

    name: str
    root: Path
    left: Mapping[int, Path]
    right: Mapping[int, Path]
    poses: Mapping[int, np.ndarray]
    poses_path: Path
    calibration: Calibration
    source_hw: tuple[int, int]
    sparse_depth: Mapping[int, Path] = field(default_factory=dict)
    gt_depth: Mapping[int, Path] = field(default_factory=dict)
    layout: str = "kitti"
    metadata_files: tuple[Path, ...] = ()
    gt_depth_units: Optional[float] = None
    grey_images: bool = False
    response: Optional[np.ndarray] = None
    notes: tuple[str, ...] = ()


@dataclass(frozen=True)
class SequenceInfo:
    """A summary of a sequence for ``datagen check`` and run reports."""

    name: str
    layout: str
    root: Path
    frame_ids: tuple[int, ...]
    source_hw: tuple[int, int]
    target_hw: tuple[int, int]
    crop_box: tuple[int, int, int, int]
    intrinsics: np.ndarray
    baseline: Optional[float]
    stereo: bool
    poses_path: Path
    path_length_m: float
    sparse_depth_frames: int
    gt_depth_frames: int
    notes: tuple[str, ...] = ()


class SequenceReader:
    """Reads frames of one sequence at the target size.

    Args:
        source: the checked files of the sequence.
        target_hw: (H, W) target size, pixels.
        dvso_baseline_constant: the 0.54 of the DVSO encoding.
        convert_grey: accept grey images and convert them to RGB (``data.convert_grey``;
            always on for a layout of grey images).
    """

    def __init__(
        self,
        source: SequenceSource,
        target_hw: tuple[int, int],
        dvso_baseline_constant: float = 0.54,
        convert_grey: bool = False,
    ):
        self.source = source
        self.target_hw = tuple(target_hw)
        self.dvso_baseline_constant = dvso_baseline_constant
        self.convert_grey = convert_grey or source.grey_images
        self.crop_box: CropBox = compute_crop_box(source.source_hw, self.target_hw)
        cal = source.calibration
        self.intrinsics = target_intrinsics(cal.fx, cal.fy, cal.cx, cal.cy, self.crop_box)
        self.frame_ids: tuple[int, ...] = tuple(sorted(source.left))
        # Computed once: callers check it often (a few stats), long sequences have many paths.
        folders = {p.parent for p in (*source.left.values(), *source.right.values())}
        self._opened_from: tuple[Path, ...] = (*source.metadata_files, *sorted(folders))
        self.stereo_transform: Optional[np.ndarray] = None
        # Each image is read by several tasks of a run (keyframe, temporal and far frame, preview).
        self._images = ImageCache()
        if source.right:
            s = np.eye(4, dtype=np.float32)
            s[0, 3] = cal.baseline
            self.stereo_transform = s

    @property
    def name(self) -> str:
        """The sequence's name."""
        return self.source.name

    @property
    def is_stereo(self) -> bool:
        """Whether the sequence has right images."""
        return bool(self.source.right)

    @property
    def info(self) -> SequenceInfo:
        """Summary of the sequence for ``datagen check``: frames, sizes, intrinsics, baseline, poses, depth files."""
        ids = self.frame_ids
        poses = np.stack([self.source.poses[i] for i in ids])
        return SequenceInfo(
            name=self.source.name,
            layout=self.source.layout,
            root=self.source.root,
            frame_ids=ids,
            source_hw=self.source.source_hw,
            target_hw=self.target_hw,
            crop_box=self.crop_box.as_tuple(),
            intrinsics=self.intrinsics,
            baseline=self.source.calibration.baseline if self.is_stereo else None,
            stereo=self.is_stereo,
            poses_path=self.source.poses_path,
            path_length_m=path_length(poses),
            sparse_depth_frames=len(self.source.sparse_depth),
            gt_depth_frames=len(self.source.gt_depth),
            notes=self.source.notes,
        )

    def temporal_ids(self, frame_id: int, count: int = 2, dilation: int = 1) -> list[int]:
        """The temporal frames of ``frame_id`` that exist, in the official order.

        For ``count`` 2 and dilation 1 these are ``[t-1, t+1]``; frames missing
        from the sequence are left out (a sample needs all of them, masks do not).
        """
        return [frame_id + o for o in frame_offsets(count, dilation) if frame_id + o in self.source.left]

    def pose(self, frame_id: int) -> np.ndarray:
        """(4, 4) float32 camera-to-world pose of the left camera."""
        return self.source.poses[self._check_id(frame_id)].astype(np.float32)

    def image_path(self, frame_id: int, right: bool = False) -> Path:
        """The file :meth:`read_image` reads."""
        paths = self.source.right if right else self.source.left
        return paths[self._check_id(frame_id)]

    @property
    def opened_from(self) -> tuple[Path, ...]:
        """What opening the reader read: metadata files and the image folders.

        When one of them changes (new poses, frames added or removed), a
        reader kept open from before no longer matches the dataset.
        """
        return self._opened_from

    def read_image(self, frame_id: int, right: bool = False) -> np.ndarray:
        """(H, W, 3) uint8 RGB at the target size; a decode failure names the file.

        Raises:
            DatasetError: undecodable or truncated, another size, or not RGB
                (grey without ``convert_grey``).
        """
        path = self.image_path(frame_id, right)
        return self._images.read(path, functools.partial(self._decode_image, path, frame_id))

    def _decode_image(self, path: Path, frame_id: int) -> np.ndarray:
        """:meth:`read_image` without the cache."""
        try:
            with Image.open(path) as img:
                check_colour_mode(img.mode, path, frame_id, self.convert_grey)
                if (img.height, img.width) != self.source.source_hw:
                    raise DatasetError(
                        f"image is {img.width}x{img.height}, the sequence's images are "
                        f"{self.source.source_hw[1]}x{self.source.source_hw[0]}",
                        path,
                    )
                image = crop_resize_image(img, self.crop_box, self.target_hw)
        except DECODE_ERRORS as exc:
            raise DatasetError(f"cannot decode image of frame {frame_id}: {exc}", path) from None
        # NOTE: after the resize, as the official TUM-Mono loader (its lookup indexes the resized pixels).
        return image if self.source.response is None else self.source.response[image]

    def read_frame(self, frame_id: int, stereo: bool = True, depth: bool = True) -> Frame:
        """One frame with its stereo image and depth targets where present."""
        self._check_id(frame_id)
        sparse = gt = None
        if depth and frame_id in self.source.sparse_depth:
            cal = self.source.calibration
            sparse = dvso_inverse_depth(
                self.source.sparse_depth[frame_id],
                self.crop_box,
                self.target_hw,
                self.source.source_hw,
                cal.fx,
                self.dvso_baseline_constant,
            )
        if depth and frame_id in self.source.gt_depth:
            gt = self._gt_inverse_depth(self.source.gt_depth[frame_id])
        with_stereo = stereo and self.is_stereo
        return Frame(
            sequence=self.source.name,
            frame_id=frame_id,
            image=self.read_image(frame_id),
            pose=self.pose(frame_id),
            intrinsics=self.intrinsics.copy(),
            stereo_image=self.read_image(frame_id, right=True) if with_stereo else None,
            stereo_transform=self.stereo_transform.copy() if with_stereo else None,
            sparse_inv_depth=sparse,
            gt_inv_depth=gt,
        )

    def _gt_inverse_depth(self, path: Path) -> np.ndarray:
        """(H, W) float32 inverse depth of a GT depth PNG in the sequence's encoding."""
        units = self.source.gt_depth_units
        if units is None:
            return lidar_inverse_depth(path, self.crop_box, self.target_hw)
        return tum_inverse_depth(path, self.crop_box, self.target_hw, self.source.source_hw, units)

    def _check_id(self, frame_id: int) -> int:
        if frame_id not in self.source.left:
            raise DatasetError(f"sequence {self.source.name} has no frame {frame_id}", self.source.root)
        return frame_id


def list_frame_images(folder: Path, what: str) -> dict[int, Path]:
    """Frame id -> image path for numerically named images (``000168.png``)."""
    images: dict[int, Path] = {}
    for path in sorted(folder.iterdir()):
        if path.suffix.lower() not in IMAGE_SUFFIXES or not path.is_file():
            continue
        if not path.stem.isdigit():
            raise DatasetError(f"{what} image name is not a frame number (expected e.g. 000168.png)", path)
        frame_id = int(path.stem)
        if frame_id in images:
            raise DatasetError(f"two {what} images for frame {frame_id}: {images[frame_id].name}", path)
        images[frame_id] = path
    return images


def common_image_size(paths: Mapping[int, Path], what: str, convert_grey: bool = False) -> Optional[tuple[int, int]]:
    """(H, W) shared by all images (headers only); raises naming the odd file.

    Every image must also be RGB, or grey with ``convert_grey``
    (:func:`~datagen.readers.image_modes.check_colour_mode`).
    """
    size = None
    first = None
    for frame_id in sorted(paths):
        path = paths[frame_id]
        try:
            with Image.open(path) as img:
                hw, mode = (img.height, img.width), img.mode
        except DECODE_ERRORS as exc:
            raise DatasetError(f"unreadable {what} image: {exc}", path) from None
        check_colour_mode(mode, path, frame_id, convert_grey)
        if size is None:
            size, first = hw, path
        elif hw != size:
            raise DatasetError(
                f"{what} image is {hw[1]}x{hw[0]} but {first.name} is {size[1]}x{size[0]}; "
                "all images of a sequence must have one size",
                path,
            )
    return size


def check_right_images(left: Mapping[int, Path], right: Mapping[int, Path], right_dir: Path) -> None:
    """A sequence is monocular (no right images) or stereo for every frame."""
    if not right:
        return
    missing = sorted(set(left) - set(right))
    if missing:
        shown = ", ".join(str(m) for m in missing[:5]) + (" ..." if len(missing) > 5 else "")
        raise DatasetError(
            f"right image missing for {len(missing)} frame(s) that have a left image: {shown} "
            f"(a sequence needs right images for every frame, or none for a monocular dataset)",
            right_dir,
        )


def depth_files(folder: Path, frame_ids) -> dict[int, Path]:
    """Frame id -> depth PNG for the frames that have one; empty when the folder is absent."""
    if not folder.is_dir():
        return {}
    return {i: folder / f"{i:06d}.png" for i in frame_ids if (folder / f"{i:06d}.png").is_file()}
