"""Training MonoRec on shards: stages, loop, checkpoints, schedule, logs (``monorec.training.run.train``)."""
