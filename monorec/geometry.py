"""Pinhole-camera geometry: back-projection, projection, relative poses, warping.

Conventions (fixed by docs/design.md; trained checkpoints depend on them):

* Camera frame: x right, y down, z forward. Depth is the z coordinate in metres.
* Intrinsics are 4 x 4 matrices ``K`` in pixels of the image at hand:
  ``[[fx, 0, cx, 0], [0, fy, cy, 0], [0, 0, 1, 0], [0, 0, 0, 1]]``.
* Poses are 4 x 4 camera-to-world matrices. A frame is warped into the keyframe
  with ``inverse(pose_frame) @ pose_keyframe`` (keyframe camera -> frame camera).
* Pixel ``(x, y)`` with integer coordinates back-projects to ``d * K^-1 [x, y, 1]``.
* Projected pixel coordinates are normalised for ``grid_sample`` as
  ``(u / (W - 1) - 0.5) * 2`` and clamped to [-2, 2], then sampled with
  ``align_corners=False`` and zero padding. That normalisation and
  ``align_corners=False`` do not agree (pixel ``u`` is read at
  ``u * W / (W - 1) - 0.5``); this is the official MonoRec behaviour and is kept
  on purpose.

Everything is batched, float32 and device-agnostic; shapes are ``(B, C, H, W)``.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

# The official projection adds this to z before dividing (no check for z <= 0).
PROJECTION_EPS = 1e-7
GRID_CLAMP = 2.0
# Pixels that land on the frame's edge up to float rounding still count as inside.
INSIDE_TOLERANCE = 1e-3


def pixel_rays(intrinsics: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """Viewing rays ``K^-1 [x, y, 1]`` of every pixel (points at depth 1).

    Args:
        intrinsics: (B, 4, 4) intrinsics of the image the pixels belong to.
        height: Image height H.
        width: Image width W.

    Returns:
        (B, 3, H*W) rays in camera coordinates, pixels in row-major order.
    """
    device, dtype = intrinsics.device, intrinsics.dtype
    ys, xs = torch.meshgrid(
        torch.arange(height, device=device, dtype=dtype),
        torch.arange(width, device=device, dtype=dtype),
        indexing="ij",
    )
    pixels = torch.stack([xs.reshape(-1), ys.reshape(-1), torch.ones_like(xs).reshape(-1)])
    inv_k = torch.inverse(intrinsics)[:, :3, :3]
    return inv_k @ pixels


def backproject(depth: torch.Tensor, intrinsics: torch.Tensor) -> torch.Tensor:
    """Lift a depth map to 3-D points in its own camera frame.

    Args:
        depth: (B, 1, H, W) depth in metres (z coordinate, not ray length).
        intrinsics: (B, 4, 4) intrinsics of the depth map's camera.

    Returns:
        (B, 3, H*W) points ``depth * K^-1 [x, y, 1]``.
    """
    b, _, h, w = depth.shape
    return pixel_rays(intrinsics, h, w) * depth.reshape(b, 1, h * w)


def project(
    points: torch.Tensor, intrinsics: torch.Tensor, transform: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Project 3-D points into a camera.

    Args:
        points: (B, 3, N) points in the source camera frame.
        intrinsics: (B, 4, 4) intrinsics of the target camera.
        transform: (B, 4, 4) source camera -> target camera.

    Returns:
        ``(pixels, z)``: (B, 2, N) pixel coordinates ``(u, v)`` of the target
        image and (B, 1, N) depth of the points in the target camera.
    """
    projection = (intrinsics @ transform)[:, :3, :]
    cam = projection[:, :, :3] @ points + projection[:, :, 3:]
    z = cam[:, 2:3]
    # NOTE: like the official code, no special case for z <= 0; callers that
    # care (``warp_frame``) check ``z`` themselves.
    return cam[:, :2] / (z + PROJECTION_EPS), z


def relative_pose(pose_frame: torch.Tensor, pose_keyframe: torch.Tensor) -> torch.Tensor:
    """Transform from the keyframe camera to a frame's camera.

    Args:
        pose_frame: (B, 4, 4) camera-to-world pose of the frame.
        pose_keyframe: (B, 4, 4) camera-to-world pose of the keyframe.

    Returns:
        (B, 4, 4) ``inverse(pose_frame) @ pose_keyframe``.
    """
    return torch.inverse(pose_frame) @ pose_keyframe


def stereo_pose(pose_keyframe: torch.Tensor, baseline: float) -> torch.Tensor:
    """Camera-to-world pose of the right stereo camera: ``pose_keyframe @ S``.

    Args:
        pose_keyframe: (B, 4, 4) camera-to-world pose of the left camera.
        baseline: Metres; ``S`` is the identity with ``S[0, 3] = baseline``.
    """
    s = torch.eye(4, dtype=pose_keyframe.dtype, device=pose_keyframe.device)
    s[0, 3] = baseline
    return pose_keyframe @ s


def normalize_pixels(pixels: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """Official grid normalisation of pixel coordinates, clamped to [-2, 2].

    Args:
        pixels: (..., 2) pixel coordinates ``(u, v)``.
        height: Height H of the sampled image.
        width: Width W of the sampled image.

    Returns:
        (..., 2) ``((u / (W - 1) - 0.5) * 2, (v / (H - 1) - 0.5) * 2)``.
    """
    scale = pixels.new_tensor([1.0 / (width - 1), 1.0 / (height - 1)])
    return ((pixels * scale - 0.5) * 2).clamp(-GRID_CLAMP, GRID_CLAMP)


def sweep_coefficients(
    keyframe_intrinsics: torch.Tensor,
    frame_intrinsics: torch.Tensor,
    keyframe_to_frame: torch.Tensor,
    height: int,
    width: int,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-pixel terms that make projection at any depth a multiply-add.

    A keyframe pixel with ray ``r`` at depth ``d`` lands in the frame at
    ``(d * a + t)`` in homogeneous pixel coordinates with ``a = P[:, :3] r`` and
    ``t = P[:, 3]``, ``P = (K_frame @ T)[:3]``.

    Args:
        keyframe_intrinsics: (B, 4, 4).
        frame_intrinsics: (B, 4, 4).
        keyframe_to_frame: (B, 4, 4) keyframe camera -> frame camera.
        height: Image height H.
        width: Image width W.

    Returns:
        ``(a, t)``: (B, 3, H*W) and (B, 3, 1).
    """
    projection = (frame_intrinsics @ keyframe_to_frame)[:, :3, :]
    rays = pixel_rays(keyframe_intrinsics, height, width)
    return projection[:, :, :3] @ rays, projection[:, :, 3:]


def sweep_grid(a: torch.Tensor, t: torch.Tensor, depths: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """Sampling grids of a frame for fronto-parallel planes at given depths.

    Args:
        a: (B, 3, H*W) from :func:`sweep_coefficients`.
        t: (B, 3, 1) from :func:`sweep_coefficients`.
        depths: (D,) or (B, D) depths in metres.
        height: Image height H.
        width: Image width W.

    Returns:
        (B, D*H, W, 2) normalised grids, depth-major: rows ``d*H .. d*H + H - 1``
        belong to depth ``d``. Stacking depths along the grid height lets one
        ``grid_sample`` call warp an image to all depths without copying it D times.
    """
    b = a.shape[0]
    depths = depths.reshape(-1 if depths.dim() == 1 else b, depths.shape[-1], 1, 1).expand(b, -1, 1, 1)
    # (B, D, 3, HW): homogeneous frame pixel of every keyframe pixel at every depth.
    cam = torch.addcmul(t.unsqueeze(1), depths, a.unsqueeze(1))
    # In place from here: this runs once per sweep chunk on large tensors.
    pixels = cam[:, :, :2].div_(cam[:, :, 2:3].add_(PROJECTION_EPS))
    scale = pixels.new_tensor([1.0 / (width - 1), 1.0 / (height - 1)]).view(2, 1)
    pixels.mul_(scale).sub_(0.5).mul_(2).clamp_(-GRID_CLAMP, GRID_CLAMP)
    return pixels.transpose(2, 3).reshape(b, -1, width, 2)


def warp_frame(
    frame: torch.Tensor,
    depth: torch.Tensor,
    keyframe_pose: torch.Tensor,
    frame_pose: torch.Tensor,
    keyframe_intrinsics: torch.Tensor,
    frame_intrinsics: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Warp a frame into the keyframe using a per-pixel keyframe depth map.

    Differentiable in ``frame``, ``depth`` and the poses. This is the warp the
    mask-generation stage uses (stereo frame with D_t, temporal frames with
    D_t^S); it samples exactly as the cost volume does.

    Args:
        frame: (B, C, H_f, W_f) image to warp (any value range; zero padding).
        depth: (B, 1, H, W) keyframe depth in metres (convert inverse depth with
            ``1 / inv_depth`` first). Pixels with depth <= 0 are invalid.
        keyframe_pose: (B, 4, 4) camera-to-world pose of the keyframe.
        frame_pose: (B, 4, 4) camera-to-world pose of the frame (for the stereo
            frame: :func:`stereo_pose`).
        keyframe_intrinsics: (B, 4, 4) intrinsics of the keyframe.
        frame_intrinsics: (B, 4, 4) intrinsics of the frame; defaults to the
            keyframe's (the stereo case).

    Returns:
        ``(warped, valid)``: (B, C, H, W) the frame seen from the keyframe, and
        (B, 1, H, W) bool, True where the depth is positive, the point lies in
        front of the frame camera and projects inside the frame
        (0 <= u <= W_f - 1, 0 <= v <= H_f - 1, up to 1e-3 pixel).
    """
    if frame_intrinsics is None:
        frame_intrinsics = keyframe_intrinsics
    h, w = depth.shape[-2:]
    warp = FrameWarp(keyframe_pose, frame_pose, keyframe_intrinsics, frame_intrinsics, h, w)
    return warp(frame, depth)


class FrameWarp:
    """:func:`warp_frame` for fixed poses and intrinsics: the rays and the projection are computed once.

    Calling it with ``(frame, depth)`` gives what :func:`warp_frame` gives, bit
    for bit (the same operations); a multi-scale loss warps the same frames
    with several depth maps.

    Args:
        keyframe_pose, frame_pose, keyframe_intrinsics, frame_intrinsics: (B, 4, 4)
            as :func:`warp_frame` (``frame_intrinsics`` required).
        height, width: the keyframe depth map's size H, W.
    """

    def __init__(
        self,
        keyframe_pose: torch.Tensor,
        frame_pose: torch.Tensor,
        keyframe_intrinsics: torch.Tensor,
        frame_intrinsics: torch.Tensor,
        height: int,
        width: int,
    ):
        self.rays = pixel_rays(keyframe_intrinsics, height, width)  # (B, 3, H*W), as backproject
        self.projection = (frame_intrinsics @ relative_pose(frame_pose, keyframe_pose))[:, :3, :]  # as project

    def __call__(self, frame: torch.Tensor, depth: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(warped, valid)`` of :func:`warp_frame` for a (B, C, H_f, W_f) frame and a (B, 1, H, W) depth."""
        b, _, h, w = depth.shape
        hf, wf = frame.shape[-2:]
        points = self.rays * depth.reshape(b, 1, h * w)
        cam = self.projection[:, :, :3] @ points + self.projection[:, :, 3:]
        z = cam[:, 2:3]
        pixels = (cam[:, :2] / (z + PROJECTION_EPS)).transpose(1, 2).reshape(b, h, w, 2)
        warped = F.grid_sample(
            frame, normalize_pixels(pixels, hf, wf), mode="bilinear", padding_mode="zeros", align_corners=False
        )
        u, v = pixels[..., 0], pixels[..., 1]
        tol = INSIDE_TOLERANCE
        inside = (u >= -tol) & (u <= wf - 1 + tol) & (v >= -tol) & (v <= hf - 1 + tol)
        valid = inside & (z.reshape(b, h, w) > 0) & (depth[:, 0] > 0)
        return warped, valid.unsqueeze(1)


def warp_frame_to_depths(
    frame: torch.Tensor,
    depths: torch.Tensor,
    keyframe_pose: torch.Tensor,
    frame_pose: torch.Tensor,
    keyframe_intrinsics: torch.Tensor,
    frame_intrinsics: torch.Tensor | None = None,
) -> torch.Tensor:
    """Warp a frame into the keyframe for each of several constant depths.

    Args:
        frame: (B, C, H, W) image to warp.
        depths: (D,) or (B, D) depths in metres.
        keyframe_pose: (B, 4, 4) camera-to-world pose of the keyframe.
        frame_pose: (B, 4, 4) camera-to-world pose of the frame.
        keyframe_intrinsics: (B, 4, 4).
        frame_intrinsics: (B, 4, 4); defaults to the keyframe's.

    Returns:
        (B, D, C, H, W) warped images (zeros where the warp leaves the frame).
    """
    if frame_intrinsics is None:
        frame_intrinsics = keyframe_intrinsics
    b, c, h, w = frame.shape
    a, t = sweep_coefficients(keyframe_intrinsics, frame_intrinsics, relative_pose(frame_pose, keyframe_pose), h, w)
    grid = sweep_grid(a, t, depths, h, w)
    warped = F.grid_sample(frame, grid, mode="bilinear", padding_mode="zeros", align_corners=False)
    return warped.reshape(b, c, -1, h, w).transpose(1, 2)
