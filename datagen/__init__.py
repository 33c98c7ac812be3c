"""The pipelines: readers, mask stages, shards, point clouds, synthetic scenes and the ``datagen`` command.

The top layer: no other package imports it, so it exports nothing (``__all__``
is empty); its entry point is the ``datagen`` command (:mod:`datagen.cli`).
"""

__all__: list[str] = []
