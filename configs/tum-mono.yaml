# TUM-Mono VO with DSO poses as the official MonoRec loader reads it (docs/tum.md):
# the tum-mono layout at the official 480 x 640. Monocular and without depth
# targets: build-shards --no-masks, then monorec predict / pointcloud.
data:
  layout: tum-mono
  target_size: [480, 640]
  tum_mono:
    pose_scale: 1.0   # DSO's scale is arbitrary: the official scale_factor
