"""`datagen demo`: synth, check, build-masks, evaluate and shards on a fresh (small) sequence."""

import shlex
from pathlib import Path

import pytest
import torch

from datagen.cli import main
from monorec.cli import main as monorec

SMALL = ["--set", "demo.frames=5", "--set", "demo.size=[64,128]", "--set", "data.target_size=[64,128]"]


def test_demo_runs_every_step_and_says_where_outputs_are(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), *SMALL]) == 0
    text = capsys.readouterr().out
    for step in ("[1] synth", "[2] check", "[3] masks", "[4] evaluate", "[5] shards"):
        assert step in text
    assert f"masks:    {out / 'masks/sequences/00/mvobj_mask'}" in text
    assert "previews: " in text and "IoU" in text and "parked rejection" in text
    assert "verify: ok" in text and "mvobj_mask (" in text  # shards built with the fresh masks
    assert sorted(p.name for p in (out / "masks/sequences/00/mvobj_mask").iterdir()) == [
        f"{i:06d}.npy" for i in range(5)
    ]
    # A second demo with another seed renders a new scene into the same folder: nothing stale is reused.
    assert main(["demo", "--out", str(out), *SMALL, "--set", "demo.seed=1"]) == 0
    assert "0 to compute" not in capsys.readouterr().err


@pytest.mark.slow
def test_demo_ends_with_a_train_command_that_trains_on_its_shards(tmp_path, capsys, torch_cache):
    # The printed command as a user copies it; the suite's cache holds the ImageNet ResNet-18 (tests/conftest.py).
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), *SMALL]) == 0
    lines = capsys.readouterr().out.rstrip().splitlines()
    assert lines[-2].startswith("next: train on the shards")
    argv = shlex.split(lines[-1])
    assert argv[:2] == ["monorec", "train"] and argv[-2:] == ["--set", "trainer.max_steps=2"]
    assert argv[argv.index("--shards") + 1] == str(out / "shards")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # small kernels on a shared 2-core machine
    try:
        assert monorec(argv[1:]) == 0
    finally:
        torch.set_num_threads(threads)
    run = Path(argv[argv.index("--out") + 1])
    assert (run / "model_best.pth").is_file() and "step" in (run / "steps.csv").read_text()
    assert "pretrained_resnet: imagenet" in (run / "config.yaml").read_text()
