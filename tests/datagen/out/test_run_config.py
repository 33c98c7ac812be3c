"""The config recorded in OUT (datagen/out/run_config.py)."""

from base.config import config_hash
from datagen.config import load_pipeline_config
from datagen.out.names import run_config_path
from datagen.out.run_config import record_config, recorded_config


def test_recorded_config_loads_back_to_the_same_hash(tmp_path):
    cfg = load_pipeline_config(None, ["data.target_size=[64,128]", "workflow.work_dir=/somewhere/else"])
    assert recorded_config(tmp_path) is None
    record_config(tmp_path, cfg)
    back = recorded_config(tmp_path)
    assert back == cfg and config_hash(back) == config_hash(cfg)
    assert f"config_hash: {config_hash(cfg)}" in run_config_path(tmp_path).read_text()
