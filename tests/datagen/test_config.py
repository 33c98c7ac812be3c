"""Config loading: defaults, files, extends, --set overrides and every rejection."""

from pathlib import Path

import pytest

from base.config import ConfigError, config_hash, describe_schema, dump_yaml, markdown_reference, parse_override
from datagen.config import PipelineConfig, load_pipeline_config

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def write(tmp_path: Path, text: str, name: str = "c.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_defaults_are_the_papers_values():
    cfg = load_pipeline_config()
    assert cfg.perceptual.vgg16.stereo_threshold == 12.0
    assert cfg.perceptual.vgg16.temporal_threshold == 8.0
    assert cfg.moving.depth_ratio_threshold == 1.5
    assert cfg.moving.min_votes == 2
    assert cfg.match.iou_threshold == 0.25
    assert cfg.match.moving_ratio_threshold == 0.4
    assert cfg.cost_volume.inv_depth_min_max == (0.33, 0.0025)
    assert cfg.cost_volume.depth_steps == 32
    assert cfg.data.target_size == (256, 512)


@pytest.mark.parametrize("name", ["paper.yaml", "classical.yaml", "demo.yaml", "tum-rgbd.yaml", "tum-mono.yaml"])
def test_shipped_configs_load(name):
    cfg = load_pipeline_config(CONFIGS / name)
    assert isinstance(cfg, PipelineConfig)


def test_shipped_backends():
    assert load_pipeline_config(CONFIGS / "paper.yaml").instances.backend == "maskrcnn"
    assert load_pipeline_config(CONFIGS / "paper.yaml").depth.backend == "monorec"
    assert load_pipeline_config(CONFIGS / "paper.yaml").perceptual.backend == "vgg16"
    classical = load_pipeline_config(CONFIGS / "classical.yaml")
    assert (classical.instances.backend, classical.depth.backend, classical.perceptual.backend) == (
        "files",
        "classical",
        "ssim",
    )
    demo = load_pipeline_config(CONFIGS / "demo.yaml")
    assert demo.moving == classical.moving and demo.perceptual == classical.perceptual


def test_tum_configs_set_the_layout_and_the_official_size():
    rgbd = load_pipeline_config(CONFIGS / "tum-rgbd.yaml").data
    assert (rgbd.layout, rgbd.target_size) == ("tum-rgbd", (480, 640))
    assert rgbd.tum_rgbd.intrinsics == (535.4, 539.2, 320.1, 247.6)
    assert (rgbd.tum_rgbd.depth_factor, rgbd.tum_rgbd.depth_correction) == (5000.0, 1.035)
    mono = load_pipeline_config(CONFIGS / "tum-mono.yaml").data
    assert (mono.layout, mono.target_size, mono.tum_mono.pose_scale) == ("tum-mono", (480, 640), 1.0)


def test_config_is_frozen():
    cfg = load_pipeline_config()
    with pytest.raises(Exception):
        cfg.moving.min_votes = 3


def test_file_values_and_types(tmp_path):
    cfg = load_pipeline_config(write(tmp_path, "moving: {depth_ratio_threshold: 2}\ndata: {target_size: [128, 256]}\n"))
    assert cfg.moving.depth_ratio_threshold == 2.0 and isinstance(cfg.moving.depth_ratio_threshold, float)
    assert cfg.data.target_size == (128, 256)
    assert cfg.moving.min_votes == 2  # untouched keys keep defaults


def test_unknown_key_names_key_and_file(tmp_path):
    path = write(tmp_path, "moving:\n  depth_ratio_treshold: 1.6\n")
    with pytest.raises(ConfigError, match=r"c\.yaml: unknown key 'moving\.depth_ratio_treshold'"):
        load_pipeline_config(path)


def test_unknown_section(tmp_path):
    with pytest.raises(ConfigError, match=r"c\.yaml: unknown key 'movng'"):
        load_pipeline_config(write(tmp_path, "movng: {}\n"))


@pytest.mark.parametrize(
    "text, key",
    [
        ("moving: {min_votes: two}", "moving.min_votes"),
        ("moving: {min_votes: 2.5}", "moving.min_votes"),
        ("export: {previews: 1}", "export.previews"),
        ("data: {target_size: 256}", "data.target_size"),
        ("instances: {backend: detectron}", "instances.backend"),
        ("instances: {maskrcnn: {classes: car}}", "instances.maskrcnn.classes"),
        ("data: {poses: 3}", "data.poses"),
        ("moving: 3", "moving"),
    ],
)
def test_wrong_type_names_key_and_file(tmp_path, text, key):
    with pytest.raises(ConfigError) as info:
        load_pipeline_config(write(tmp_path, text))
    assert "c.yaml" in str(info.value) and key in str(info.value)


@pytest.mark.parametrize(
    "text, key",
    [
        ("moving: {depth_ratio_threshold: 0.9}", "moving.depth_ratio_threshold"),
        ("moving: {min_votes: 4}", "moving.min_votes"),
        ("match: {iou_threshold: 1.5}", "match.iou_threshold"),
        ("match: {moving_ratio_threshold: -0.1}", "match.moving_ratio_threshold"),
        ("data: {target_size: [250, 512]}", "data.target_size"),
        ("data: {target_size: [100000, 200000]}", "data.target_size"),
        ("cost_volume: {depth_steps: 1}", "cost_volume.depth_steps"),
        ("cost_volume: {inv_depth_min_max: [0.0025, 0.33]}", "cost_volume.inv_depth_min_max"),
        ("depth: {classical: {sgbm: {num_disparities: 100}}}", "depth.classical.sgbm.num_disparities"),
    ],
)
def test_out_of_range_names_key_and_file(tmp_path, text, key):
    with pytest.raises(ConfigError) as info:
        load_pipeline_config(write(tmp_path, text))
    assert "c.yaml" in str(info.value) and key in str(info.value)


def test_set_overrides_file(tmp_path):
    path = write(tmp_path, "moving: {depth_ratio_threshold: 2.0}\n")
    cfg = load_pipeline_config(path, ["moving.depth_ratio_threshold=1.7", "instances.files.class_map={1: car}"])
    assert cfg.moving.depth_ratio_threshold == 1.7
    assert cfg.instances.files.class_map == {1: "car"}


def test_set_repeated_last_wins():
    cfg = load_pipeline_config(None, ["match.iou_threshold=0.3", "match.iou_threshold=0.35"])
    assert cfg.match.iou_threshold == 0.35


def test_set_errors_name_the_override():
    with pytest.raises(ConfigError, match=r"--set match\.iou=0\.3: unknown key 'match\.iou'"):
        load_pipeline_config(None, ["match.iou=0.3"])
    with pytest.raises(ConfigError, match=r"--set match\.iou_threshold=high: match\.iou_threshold"):
        load_pipeline_config(None, ["match.iou_threshold=high"])
    with pytest.raises(ConfigError, match=r"--set nosuch\.key=1: unknown key 'nosuch'"):
        load_pipeline_config(None, ["nosuch.key=1"])


@pytest.mark.parametrize("item", ["novalue", "=3", "a..b=1"])
def test_malformed_override(item):
    with pytest.raises(ConfigError, match="section.key=value"):
        parse_override(item)


def test_extends_merges_and_names_the_right_file(tmp_path):
    write(tmp_path, "moving: {depth_ratio_threshold: 2.0, min_votes: 3}\n", "base.yaml")
    top = write(tmp_path, "extends: base.yaml\nmoving: {min_votes: 1}\n", "top.yaml")
    cfg = load_pipeline_config(top)
    assert (cfg.moving.depth_ratio_threshold, cfg.moving.min_votes) == (2.0, 1)
    write(tmp_path, "match: {iou_threshold: 7}\n", "bad_base.yaml")
    with pytest.raises(ConfigError, match=r"bad_base\.yaml: match\.iou_threshold"):
        load_pipeline_config(write(tmp_path, "extends: bad_base.yaml\n", "top2.yaml"))


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(ConfigError, match="cannot read config file"):
        load_pipeline_config(tmp_path / "absent.yaml")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_pipeline_config(write(tmp_path, "moving: [unclosed\n"))
    with pytest.raises(ConfigError, match="top level must be a mapping"):
        load_pipeline_config(write(tmp_path, "- a\n- b\n"))


def test_safe_loading_rejects_python_tags(tmp_path):
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_pipeline_config(write(tmp_path, "runtime: !!python/object/apply:os.system ['true']\n"))


def test_dump_round_trip(tmp_path):
    cfg = load_pipeline_config(None, ["moving.min_votes=3", "data.target_size=[64,128]"])
    again = load_pipeline_config(write(tmp_path, dump_yaml(cfg)))
    assert again == cfg


def test_config_hash_tracks_changes():
    a = load_pipeline_config()
    b = load_pipeline_config(None, ["moving.depth_ratio_threshold=1.6"])
    assert config_hash(a.moving) != config_hash(b.moving)
    assert config_hash(a.instances) == config_hash(b.instances)


def test_every_leaf_is_documented():
    rows = describe_schema(PipelineConfig)
    undocumented = [key for key, _, _, doc in rows if not doc]
    assert not undocumented


def test_docs_table_is_current():
    text = (Path(__file__).resolve().parents[2] / "docs" / "configuration.md").read_text()
    table = text.split("<!-- schema:start -->\n")[1].split("<!-- schema:end -->")[0].strip()
    assert table == markdown_reference(PipelineConfig).strip(), "run: python docs/generate_config_tables.py"


def test_target_size_names_the_image_size_limit():
    with pytest.raises(ConfigError) as info:
        load_pipeline_config(None, ["data.target_size=[100000,200000]"])
    assert str(info.value) == (
        "--set data.target_size=[100000,200000]: data.target_size: each side must be at most 8192 px "
        "(the image size limit), got [100000, 200000]"
    )
    assert load_pipeline_config(None, ["data.target_size=[8192,8192]"]).data.target_size == (8192, 8192)
