# TUM RGB-D as the official MonoRec loader reads it (docs/tum.md): the tum-rgbd
# layout at the official 480 x 640 with TUM's fr3 intrinsics. The sequences are
# monocular: build-shards --no-masks, then monorec evaluate / predict / pointcloud.
data:
  layout: tum-rgbd
  target_size: [480, 640]
  tum_rgbd:
    # fr3 (default); freiburg1: [517.3, 516.5, 318.6, 255.3], freiburg2: [520.9, 521.0, 325.1, 249.7]
    intrinsics: [535.4, 539.2, 320.1, 247.6]
    depth_factor: 5000.0
    depth_correction: 1.035
