"""A step-by-step re-implementation of the official cost-volume algorithm.

Only for benchmarks: it follows the structure of MonoRec's ``CostVolumeModule``
(a Python loop over batch elements; per element all depth steps warped at once
by expanding each image D times; the border mask warped the same way; SSIM with
``avg_pool2d`` over the (D x F) warped images; the channel-weighted 3x3 average
as a ``conv3d``; then the weights), so that timings of ``monorec.cost_volume``
can be compared against it in the same run. Written for this project; it is not
the official source.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

C1, C2 = 0.01**2, 0.03**2


def ssim_error_pooled(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """(N, C, H, W) SSIM error with reflection padding and ``avg_pool2d``."""
    x, y = F.pad(x, [1, 1, 1, 1], mode="reflect"), F.pad(y, [1, 1, 1, 1], mode="reflect")
    mu_x, mu_y = F.avg_pool2d(x, 3, 1), F.avg_pool2d(y, 3, 1)
    sigma_x = F.avg_pool2d(x**2, 3, 1) - mu_x**2
    sigma_y = F.avg_pool2d(y**2, 3, 1) - mu_y**2
    sigma_xy = F.avg_pool2d(x * y, 3, 1) - mu_x * mu_y
    n = (2 * mu_x * mu_y + C1) * (2 * sigma_xy + C2)
    d = (mu_x**2 + mu_y**2 + C1) * (sigma_x + sigma_y + C2)
    return torch.clamp((1 - n / d) / 2, 0, 1)


def baseline_cost_volume(
    keyframe,
    keyframe_pose,
    keyframe_intrinsics,
    frames,
    poses,
    intrinsics,
    depths,
    alpha=10.0,
    channel_weights=(5 / 32, 16 / 32, 11 / 32),
    patch_size=3,
):
    """Same arguments as ``monorec.cost_volume.compute_cost_volume`` (lists, depths (D,)), on any one device.

    Returns:
        ``(cost_volume (B, D, H, W), single_frame_cvs: F x (B, D, H, W))``.
    """
    b, c, h, w = keyframe.shape
    n_d = depths.shape[0]
    radius = patch_size // 2 + 1
    dev = dict(device=keyframe.device)  # everything made here lives where the inputs do (CPU or CUDA)
    kernel = torch.tensor(channel_weights, **dev) / patch_size**2
    kernel = kernel.view(1, c, 1, 1, 1).repeat(1, 1, 1, patch_size, patch_size)
    ys, xs = torch.meshgrid(
        torch.arange(h, dtype=torch.float32, **dev), torch.arange(w, dtype=torch.float32, **dev), indexing="ij"
    )
    coords = torch.stack([xs.reshape(-1), ys.reshape(-1), torch.ones(h * w, **dev)])
    border = torch.zeros(1, 1, h, w, **dev)
    border[..., radius : h - radius, radius : w - radius] = 1
    cost_volumes, single = [], [[] for _ in frames]
    for i_b in range(b):
        inv_k = torch.inverse(keyframe_intrinsics[i_b])
        cam = depths.view(n_d, 1, 1) * (inv_k[:3, :3] @ coords).unsqueeze(0)
        cam = torch.cat([cam, torch.ones(n_d, 1, h * w, **dev)], 1)
        warped_images, warped_masks = [], []
        for i_f, image in enumerate(frames):
            t = torch.inverse(poses[i_f][i_b]) @ keyframe_pose[i_b]
            p = (intrinsics[i_f][i_b] @ t)[:3, :] @ cam
            uv = p[:, :2] / (p[:, 2:3] + 1e-7)
            uv[:, 0] /= w - 1
            uv[:, 1] /= h - 1
            grid = ((uv - 0.5) * 2).view(n_d, 2, h, w).permute(0, 2, 3, 1).clamp(-2, 2)
            warped_images.append(F.grid_sample(image[i_b : i_b + 1].expand(n_d, -1, -1, -1), grid, align_corners=False))
            warped_mask = F.grid_sample(border.expand(n_d, -1, -1, -1), grid, align_corners=False)
            warped_masks.append(border[0] * torch.min(warped_mask != 0, dim=0)[0])
        warped_images = torch.stack(warped_images, dim=1)  # (D, F, C, H, W)
        warped_masks = torch.stack(warped_masks)  # (F, 1, H, W)
        n = n_d * len(frames)
        diff = ssim_error_pooled(
            warped_images.reshape(n, c, h, w) + 0.5, keyframe[i_b : i_b + 1].expand(n, -1, -1, -1) + 0.5
        )
        diff = diff.view(n_d, len(frames), c, h, w).permute(1, 2, 0, 3, 4)
        sad = F.conv3d(diff, kernel, padding=(0, patch_size // 2, patch_size // 2)).squeeze(1)  # (F, D, H, W)
        sf = (1 - 2 * sad) * warped_masks
        for i_f in range(len(frames)):
            single[i_f].append(sf[i_f])
        weight = 1 - (torch.exp(-alpha * (sad - sad.min(dim=1, keepdim=True)[0]) ** 2).sum(1, keepdim=True) - 1) / (
            n_d - 1
        )
        weight = weight * warped_masks
        cv = (sad * weight).sum(0)
        weight_sum = weight.sum(0).squeeze(0)
        zero = weight_sum == 0
        cv[:, ~zero] /= weight_sum[~zero]
        cv = 1 - 2 * cv
        cv[:, zero] = 0
        cost_volumes.append(cv)
    return torch.stack(cost_volumes), [torch.stack(s) for s in single]
