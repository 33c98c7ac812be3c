"""The encoder weights a training run starts from: ``model.pretrained_resnet`` read and resolved.

``imagenet`` (the default, the paper's and the official code's) is torchvision's
ImageNet ResNet-18 from torch's hub cache, downloaded there when missing unless
``runtime.offline`` (:mod:`monorec.weights`); ``none`` is a random encoder on
purpose, with a warning; anything else is a file. The old ``hub`` reads as
``imagenet`` with a deprecation note; the old ``null`` is refused by the config
(:meth:`monorec.training.config.TrainModelConfig.check`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Literal, Optional, Union

from base import CommandError
from monorec.training.config import DEPRECATED_HUB, IMAGENET, NULL_ENCODER_REFUSED, RANDOM_ENCODER, TrainConfig
from monorec.weights import RESNET18_IMAGENET, resolve_weights

RANDOM_ENCODER_WARNING = (
    "WARNING: model.pretrained_resnet: none: the ResNet-18 encoder starts from RANDOM weights{frozen}. "
    "The paper and the official code train on ImageNet weights: set model.pretrained_resnet: imagenet "
    "(the default) unless this is on purpose."
)
HUB_DEPRECATED = (
    "note: model.pretrained_resnet: hub is deprecated and reads as imagenet (torch's hub cache, downloaded "
    "there when missing); write imagenet"
)


def encoder_weights(cfg: TrainConfig, log: Optional[Callable[[str], None]] = None) -> Union[Path, Literal[False]]:
    """The ResNet-18 weights file of the run's encoder, or False for a random one (``none``).

    Call it before any work (``monorec train`` does) so that a missing file
    stops the run at once; :func:`monorec.training.run.build_model` calls it again
    (then a cache hit) with the run's ``log``.

    Args:
        cfg: the run's configuration (``model.pretrained_resnet``, ``runtime.offline``).
        log: where the random-encoder warning and the deprecation note go; None = nowhere.

    Raises:
        WeightsError: offline and not cached, a failed download, or a missing file.
        CommandError: ``None`` (a config built in code; the loader refuses a null itself).
    """
    value = cfg.model.pretrained_resnet
    if value is None:
        raise CommandError(f"model.pretrained_resnet: {NULL_ENCODER_REFUSED}")
    say = log or (lambda text: None)
    if value == RANDOM_ENCODER:
        frozen = " and keeps them (model.freeze_resnet)" if cfg.model.freeze_resnet else ""
        say(RANDOM_ENCODER_WARNING.format(frozen=frozen))
        return False
    if value == DEPRECATED_HUB:
        say(HUB_DEPRECATED)
    explicit = None if value in (IMAGENET, DEPRECATED_HUB) else value
    return resolve_weights(RESNET18_IMAGENET, explicit, offline=cfg.runtime.offline)
