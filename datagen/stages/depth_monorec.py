"""Depth stage, ``monorec`` backend: a MonoRec DepthModule on C (D_t) and on C^S (D_t^S).

The checkpoint (official or this project's, ``depth.monorec.checkpoint``) is
loaded through :mod:`monorec.checkpoints` with its safety policy: tensors,
plain data and the official trainer config's inert stand-ins only, unless
``depth.monorec.trust_checkpoint``. Any model mode with a DepthModule works
(official full or depth-only checkpoints).

Per keyframe (the paper, supplement A):

* D_t: the DepthModule on the non-masked temporal cost volume C of the
  keyframe against its temporal frames;
* D_t^S: the same DepthModule on the static stereo cost volume C^S (the
  stereo frame alone), with the same image features.

The depths are the full-resolution outputs, ``1 / inverse depth``, in metres.
Validity: the network predicts everywhere, but where no frame of a volume
sees the pixel (the volume's validity) its prediction rests on image
features alone; those pixels are flagged invalid.

NOTE: the cost volumes use the model's own depth range and step count (what
its DepthModule was trained on); :func:`check_depth_model` refuses a model
whose settings differ from the run's ``cost_volume`` section rather than
silently using either.
"""

from __future__ import annotations

from pathlib import Path
from typing import Union

import numpy as np
import torch

from datagen.config import MonoRecDepthConfig
from datagen.errors import DatasetError
from datagen.stages.types import DepthMaps
from datagen.stages.views import KeyframeViews, matrix, network_image
from monorec import OFFICIAL_CONFIG_GLOBALS, CostVolumeConfig, model_from_checkpoint

Device = Union[str, torch.device]
CHECKPOINT_KEY = "depth.monorec.checkpoint"


class DepthCheckpointError(DatasetError):
    """The depth checkpoint is missing, unreadable or does not fit (exit code 2)."""


def load_depth_model(config: MonoRecDepthConfig, device: Device = "cpu") -> torch.nn.Module:
    """The :class:`monorec.MonoRecModel` of ``depth.monorec.checkpoint``, in eval mode on ``device``.

    Raises:
        DepthCheckpointError: no path configured, file missing, unsafe or not a
            MonoRec checkpoint with a DepthModule.
    """
    if config.checkpoint is None:
        raise DepthCheckpointError(
            f"depth.backend is 'monorec' but {CHECKPOINT_KEY} is not set: give the path of a MonoRec "
            f"checkpoint (--set {CHECKPOINT_KEY}=PATH), or use depth.backend: classical (no weights)"
        )
    path = Path(config.checkpoint).expanduser()
    if not path.is_file():
        raise DepthCheckpointError(f"MonoRec depth checkpoint not found ({CHECKPOINT_KEY})", path)
    try:
        model = model_from_checkpoint(path, allowed_globals=OFFICIAL_CONFIG_GLOBALS, trust=config.trust_checkpoint)
    except Exception as exc:  # unsafe pickle, bad file, wrong keys: all bad input
        raise DepthCheckpointError(f"cannot load the MonoRec depth checkpoint: {exc}", path) from None
    if not hasattr(model, "depth_module"):
        raise DepthCheckpointError("the checkpoint's model has no DepthModule (a mask-only checkpoint?)", path)
    return model.eval().to(device)


def check_depth_model(model: torch.nn.Module, cost_volume: CostVolumeConfig, source: object = None) -> None:
    """Refuse a model whose cost-volume settings differ from the run's ``cost_volume`` section."""
    mine = (tuple(float(v) for v in cost_volume.inv_depth_min_max), int(cost_volume.depth_steps))
    theirs = (tuple(float(v) for v in model.inv_depth_min_max), int(model.cv_depth_steps))
    if mine != theirs:
        raise DepthCheckpointError(
            f"the checkpoint's model uses inv_depth_min_max {list(theirs[0])} and {theirs[1]} depth steps, "
            f"the config's cost_volume section {list(mine[0])} and {mine[1]}; make them agree",
            source,
        )


def monorec_depth(views: KeyframeViews, model: torch.nn.Module) -> DepthMaps:
    """The depth stage, monorec backend: D_t on C and D_t^S on C^S.

    Args:
        views: keyframe, temporal frames (at least one) and stereo frame.
        model: a :class:`monorec.MonoRecModel` in eval mode (:func:`load_depth_model`).

    Returns:
        :class:`DepthMaps` in metres (full-resolution outputs).
    """
    if not views.frames:
        raise ValueError(f"frame {views.frame_id}: D_t needs at least one temporal frame")
    dev = next(model.parameters()).device
    k = matrix(views.intrinsics, dev)
    keyframe = network_image(views.keyframe, dev)
    sample = {
        "keyframe": keyframe,
        "keyframe_pose": matrix(views.pose, dev),
        "keyframe_intrinsics": k,
        "frames": [network_image(f, dev) for f in views.frames],
        "poses": [matrix(p, dev) for p in views.frame_poses],
        "intrinsics": [k] * len(views.frames),
        "stereoframe": network_image(views.stereo, dev),
        "stereoframe_pose": matrix(views.stereo_pose, dev),
        "stereoframe_intrinsics": k,
    }
    with torch.no_grad():
        features = model.image_features(keyframe)
        out = []
        for mono, stereo in ((True, False), (False, True)):
            cv = model.compute_cost_volume(sample, use_mono=mono, use_stereo=stereo)
            inv = model.predict_inverse_depths(keyframe, cv.cost_volume, image_features=features)[0]
            valid = cv.valid[:, :, 0].any(dim=1)[0]
            out.append(((1.0 / inv[0, 0]).cpu().numpy().astype(np.float32), valid.cpu().numpy()))
    (temporal, temporal_valid), (static, static_valid) = out
    return DepthMaps(temporal, temporal_valid, static, static_valid)
