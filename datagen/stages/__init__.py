"""The mask-generation stages: pure functions of their inputs and config.

| stage | module | in | out |
|---|---|---|---|
| instances | ``instances_files``, ``instances_maskrcnn`` | keyframe | :class:`Instances` |
| depth | ``depth_classical``, ``depth_monorec`` | keyframe, temporal frames, stereo frame | :class:`DepthMaps` |
| perceptual | ``perceptual`` | keyframe, warped frames, warp validity | per-pixel error and validity (torch) |
| moving | ``moving`` | images, :class:`DepthMaps`, perceptual error | :class:`MovingEvidence` |
| match | ``matching`` | instances and moving maps of t-1, t, t+1 | :class:`MatchResult` |

Stages know nothing of files or dask: readers and writers live at the edges
(``datagen.readers``, ``datagen.out``), orchestration in ``workflows``.
"""
