"""MonoRec model library: geometry, SSIM cost volume, network, checkpoints, metrics.

``__all__`` lists what other packages import from it (docs/design.md); each
name is imported on first use (:mod:`base.exports`), so importing the
package, or the shard contract ``monorec.shard_format``, does not pay for torch.
"""

from __future__ import annotations

from base import lazy_exports

_EXPORTS = {
    "mask_figures": "monorec.mask_counts",
    "OFFICIAL_CONFIG_GLOBALS": "monorec.checkpoints",
    "cloud_lines": "monorec.cli.cloud_output",
    "write_cloud_preview": "monorec.cli.cloud_output",
    "add_cloud_options": "monorec.cli.cloud_options",
    "cloud_options_from_args": "monorec.cli.cloud_options",
    "CloudFrame": "monorec.cloud_fusion",
    "CloudResult": "monorec.cloud_fusion",
    "every_nth": "monorec.cloud_fusion",
    "fuse_cloud": "monorec.cloud_fusion",
    "CostVolumeConfig": "monorec.config",
    "RuntimeConfig": "monorec.config",
    "compute_cost_volume": "monorec.cost_volume",
    "cost_volume_depths": "monorec.cost_volume",
    "ShardDataset": "monorec.data",
    "ShardError": "monorec.shard_format",
    "frame_offsets": "monorec.frames",
    "backproject": "monorec.geometry",
    "normalize_pixels": "monorec.geometry",
    "project": "monorec.geometry",
    "relative_pose": "monorec.geometry",
    "warp_frame": "monorec.geometry",
    "Mode": "monorec.model",
    "MonoRecModel": "monorec.model",
    "model_from_checkpoint": "monorec.model",
    "CloudOptions": "monorec.pointcloud",
    "image_crc32": "monorec.shard_format",
    "sample_checksum": "monorec.shard_format",
    "shard_format": "monorec.shard_format",
    "ssim_error": "monorec.ssim",
    "ssim_error_against": "monorec.ssim",
    "reference_stats": "monorec.ssim",
    "MASKRCNN_COCO": "monorec.weights",
    "VGG16_IMAGENET": "monorec.weights",
    "WeightsError": "monorec.weights",
    "hub_checkpoint_dir": "monorec.weights",
    "load_into": "monorec.weights",
    "load_state_dict": "monorec.weights",
    "resolve_weights": "monorec.weights",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
