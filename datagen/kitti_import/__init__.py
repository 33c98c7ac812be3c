"""``datagen import-kitti-depth``: KITTI's annotated depth archive into the odometry layout.

The depth benchmark's ``data_depth_annotated.zip`` names its files by raw
drive and raw frame; the odometry sequences this project reads number their
frames from 0. :mod:`~datagen.kitti_import.drives` holds the devkit's table
between the two, :mod:`~datagen.kitti_import.members` checks the archive's
member names and plans the copies (pure, before anything is written), and
:mod:`~datagen.kitti_import.copy_depth` copies the PNG bytes and summarises
each sequence.
"""
