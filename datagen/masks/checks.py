"""Everything ``build-masks`` checks before any work starts (bad input: exit code 2, nothing written).

* every sequence is stereo: the moving-pixel rule needs the stereo frame
  (D_t^S and the stereo warp), so a monocular dataset is refused;
* ``instances.backend: files``: an instance PNG for every frame the run
  reads (processed frames, their temporal frames and match neighbours);
* pretrained weights for ``maskrcnn`` and ``vgg16`` (unless their
  ``random_weights`` test option is on): found in torch's hub cache, else
  downloaded there now, or refused with ``runtime.offline``;
* ``depth.backend: monorec``: the checkpoint exists, loads safely and uses
  the config's cost-volume settings.

Dataset metadata (images, poses, calibration) is checked by
:func:`datagen.readers.open_sequences` before this.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

from datagen.config import PipelineConfig
from datagen.errors import DatasetError
from datagen.masks.pipeline import frames_used

RANDOM_WEIGHTS_WARNING = (
    "WARNING: {what} uses RANDOMLY INITIALISED WEIGHTS ({key}=true). Its output is meaningless; "
    "use this only to test the plumbing or to time the pipeline, never to make masks."
)


def check_stereo(readers: Sequence[Any]) -> None:
    """Refuse monocular sequences (masks need a stereo frame); TUM RGB-D and TUM-Mono are always monocular."""
    for reader in readers:
        if not reader.is_stereo:
            raise DatasetError(
                f"sequence {reader.name} is monocular ({reader.source.layout} layout, no right images): "
                "auxiliary masks need a stereo frame: the static depth D_t^S is computed from the stereo "
                "pair, and the moving-pixel rule warps the stereo frame (build shards with --no-masks instead)",
                reader.source.root,
            )


def check_instance_files(readers: Sequence[Any], frames: Mapping[str, Sequence[int]], config: PipelineConfig) -> None:
    """With the files backend, an instance PNG for every frame the run reads."""
    if config.instances.backend != "files":
        return
    from datagen.stages.instances_files import FileInstances

    for reader in readers:
        FileInstances.from_reader(reader, config.instances).check(frames_used(reader, frames[reader.name], config))


def check_models(config: PipelineConfig) -> list[str]:
    """Resolve weights and the depth checkpoint; return the warnings to print (random weights).

    Raises:
        WeightsError, DepthCheckpointError: a missing or unusable file (both DatasetError).
    """
    warnings: list[str] = []
    if config.instances.backend == "maskrcnn" or config.perceptual.backend == "vgg16":
        from monorec import MASKRCNN_COCO, VGG16_IMAGENET, resolve_weights  # torch: only when needed
    if config.instances.backend == "maskrcnn":
        if config.instances.maskrcnn.random_weights:
            warnings.append(RANDOM_WEIGHTS_WARNING.format(what="Mask R-CNN", key="instances.maskrcnn.random_weights"))
        else:
            resolve_weights(MASKRCNN_COCO, config.instances.maskrcnn.weights, offline=config.runtime.offline)
    if config.perceptual.backend == "vgg16":
        if config.perceptual.vgg16.random_weights:
            warnings.append(RANDOM_WEIGHTS_WARNING.format(what="VGG-16", key="perceptual.vgg16.random_weights"))
        else:
            resolve_weights(VGG16_IMAGENET, config.perceptual.vgg16.weights, offline=config.runtime.offline)
    if config.depth.backend == "monorec":
        from datagen.stages.depth_monorec import check_depth_model, load_depth_model

        model = load_depth_model(config.depth.monorec, "cpu")
        check_depth_model(model, config.cost_volume, config.depth.monorec.checkpoint)
    return warnings


def check_all(readers: Sequence[Any], frames: Mapping[str, Sequence[int]], config: PipelineConfig) -> list[str]:
    """All checks of this module, in order; returns warnings to print."""
    check_stereo(readers)
    check_instance_files(readers, frames, config)
    return check_models(config)
