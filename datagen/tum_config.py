"""The TUM layouts' config sections, ``data.tum_rgbd`` and ``data.tum_mono`` (docs/tum.md).

Kept beside :mod:`datagen.config`, which holds them in its ``data`` section:
file names, the camera and depth units of TUM RGB-D, and the pose scale
and time tolerance of TUM-Mono VO with DSO poses.
"""

from __future__ import annotations

from dataclasses import dataclass

from base import setting

# The official MonoRec TUM RGB-D loader's intrinsics (TUM's fr3 calibration), pixels of the 640 x 480 images.
TUM_FR3_INTRINSICS = (535.4, 539.2, 320.1, 247.6)


@dataclass(frozen=True)
class TumRgbdConfig:
    """TUM RGB-D (``data.layout: tum-rgbd``): list files, camera, depth units, time tolerances."""

    rgb_list: str = setting("rgb.txt", "'timestamp path' lines of the colour images ('#' comment lines skipped)")
    depth_list: str = setting("depth.txt", "'timestamp path' lines of the depth PNGs (absent: no depth targets)")
    groundtruth_file: str = setting("groundtruth.txt", "'timestamp tx ty tz qx qy qz qw' camera-to-world poses")
    intrinsics: tuple[float, float, float, float] = setting(
        TUM_FR3_INTRINSICS,
        "fx, fy, cx, cy in pixels of the stored images (default fr3, the official loader's; fr1, fr2: docs/tum.md)",
    )
    depth_factor: float = setting(5000.0, "depth PNG values per metre (TUM: 5000)", gt=0)
    depth_correction: float = setting(
        1.035, "the official loader's depth scale correction: metres = value * this / depth_factor", gt=0
    )
    max_depth_time_difference: float = setting(
        0.02, "seconds from an image to its nearest depth PNG; further: no depth target for that frame", ge=0
    )
    max_pose_gap: float = setting(
        0.05,
        "seconds between the two ground-truth poses an image time is interpolated between; images outside "
        "the ground truth or in a longer gap get no pose and are left out",
        gt=0,
    )


@dataclass(frozen=True)
class TumMonoConfig:
    """TUM-Mono VO (``data.layout: tum-mono``): file names, DSO pose scale and time tolerance."""

    images_dir: str = setting("images", "folder of the rectified images, <id:05d>.jpg")
    times_file: str = setting("times.txt", "'id time exposure' lines")
    camera_file: str = setting(
        "camera.txt", "first line 'fx fy cx cy' relative to width and height (model name first optional)"
    )
    pcalib_file: str = setting("pcalib.txt", "256 values of the camera response; images are mapped through its inverse")
    poses_file: str = setting("result.txt", "DSO's 'time tx ty tz qx qy qz qw' camera-to-world poses")
    pose_scale: float = setting(1.0, "factor on the poses' translations (DSO's scale is arbitrary)", gt=0)
    max_time_difference: float = setting(0.001, "seconds between a pose's time and its image's time", gt=0)
