"""The pipeline's pretrained weights: Mask R-CNN (COCO) and VGG-16 (ImageNet), through the one resolver.

The resolver is the model library's (:mod:`monorec.weights`): an explicit
path, else torch's hub cache under torchvision's file name, downloaded there
(checksum checked) when missing unless ``runtime.offline`` is on. A run calls
:func:`check_weights` (or :func:`resolve_weights` per model) at its edge,
before any work starts, so a missing file stops the command at once with a
:class:`WeightsError` naming the file, the cache folder and the config key.
Stages then build their models with ``weights=None`` and load the resolved
file with :func:`load_state_dict`.
"""

from __future__ import annotations

from pathlib import Path

from datagen.config import InstancesConfig, PerceptualConfig
from monorec import MASKRCNN_COCO, VGG16_IMAGENET, resolve_weights


def check_weights(instances: InstancesConfig, perceptual: PerceptualConfig, offline: bool = False) -> dict[str, Path]:
    """Resolve every weights file the configured backends need (call before any work).

    Args:
        instances: the ``instances`` section (backend ``maskrcnn`` needs weights).
        perceptual: the ``perceptual`` section (backend ``vgg16`` needs weights).
        offline: never download (``runtime.offline``).

    Returns:
        config key -> resolved file, for the backends that need one.

    Raises:
        WeightsError: the first missing file (offline) or failed download.

    NOTE: the MonoRec depth checkpoint (``depth.monorec.checkpoint``) has no
    cache default; the depth stage's own loader checks it.
    """
    found: dict[str, Path] = {}
    if instances.backend == "maskrcnn":
        found[MASKRCNN_COCO.config_key] = resolve_weights(MASKRCNN_COCO, instances.maskrcnn.weights, offline=offline)
    if perceptual.backend == "vgg16":
        found[VGG16_IMAGENET.config_key] = resolve_weights(VGG16_IMAGENET, perceptual.vgg16.weights, offline=offline)
    return found
