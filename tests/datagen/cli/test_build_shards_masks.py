"""``datagen build-shards --masks OUT`` packs only what OUT's record vouches for, under one config, holding OUT's lock.

Each case starts from a copy of the small build-masks run (5 frames, 64 x 128,
configs/classical.yaml: config A) and damages it the way a careless or
interrupted user would: a build-masks of another config killed while it
rewrote OUT, runs of two configs over disjoint frame ranges, an edited mask,
a build-masks still running. Every one is exit code 2, no shard written.
"""

from __future__ import annotations

import fcntl
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
from helpers.mask_cli import CONFIG, SMALL, build

from datagen.cli import main
from datagen.out import names
from datagen.out.lock import hold_out_lock

SEQ = "00"
B_CONFIG = ["--set", "match.moving_ratio_threshold=0.01"]  # config B: more instances moving, other masks
REPO = Path(__file__).resolve().parents[3]
KILL_AFTER_EXPORTS = 2  # the killed build-masks rewrote this many frames' files before it died
# build-masks that SIGKILLs itself once it has written KILL_AFTER_EXPORTS frames' files (argv: its arguments).
DIES_MID_REWRITE = f"""
import os, signal, sys
import datagen.masks.export as export
real, written = export.write_files, []
def write_then_die(out, files):
    entries = real(out, files)
    written.append(entries)
    if len(written) >= {KILL_AFTER_EXPORTS}:
        os.kill(os.getpid(), signal.SIGKILL)
    return entries
export.write_files = write_then_die
from datagen.cli import main
sys.exit(main(sys.argv[1:]))
"""


def _copy_run(small_masks: Path, tmp_path: Path) -> Path:
    out = tmp_path / "masks"
    shutil.copytree(small_masks, out)  # keeps mtimes: the stage cache stays valid
    return out


def _shards(dataset: Path, masks: Path, out: Path) -> int:
    argv = ["build-shards", "--config", CONFIG, "--dataset", str(dataset), "--sequences", SEQ, "--workers", "0"]
    return main([*argv, "--masks", str(masks), "--out", str(out), *SMALL])


def _nothing_written(shards: Path) -> bool:
    return not shards.exists() or not [p for p in shards.iterdir() if p.name != ".lock"]


def test_a_build_masks_killed_while_it_rewrote_out_is_refused(small_synth, small_masks, tmp_path, capsys):
    out = _copy_run(small_masks, tmp_path)
    argv = ["build-masks", "--config", CONFIG, "--dataset", small_synth, "--sequences", SEQ, "--out", out]
    argv += ["--workers", "0", "--device", "cpu", *SMALL, *B_CONFIG]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), str(REPO / "tests")])}
    killed = subprocess.run([sys.executable, "-c", DIES_MID_REWRITE, *map(str, argv)], env=env, capture_output=True)
    assert killed.returncode == -9, killed.stderr.decode()[-2000:]
    mixed = [
        f
        for f in range(5)
        if (out / f"sequences/{SEQ}/mvobj_mask/{f:06d}.npy").read_bytes()
        != (small_masks / f"sequences/{SEQ}/mvobj_mask/{f:06d}.npy").read_bytes()
    ]
    assert mixed, "the killed run left B's masks beside A's (the case under test)"
    capsys.readouterr()
    assert _shards(small_synth, out, tmp_path / "shards") == 2
    err = capsys.readouterr().err
    assert "rewriting in OUT's record" in err and "sequence 00 frames 1-3" in err
    assert _nothing_written(tmp_path / "shards")
    # build-masks B finishes the rewrite: one config again, and the shards are B's masks.
    assert build(small_synth, out, *B_CONFIG) == 0
    assert _shards(small_synth, out, tmp_path / "shards") == 0


def test_masks_of_two_configs_are_refused_and_disjoint_ranges_of_one_config_pack(small_synth, tmp_path, capsys):
    out = tmp_path / "masks"
    assert build(small_synth, out, "--frames", "0:2") == 0
    assert build(small_synth, out, "--frames", "3:4") == 0  # one config, two ranges: fine
    assert _shards(small_synth, out, tmp_path / "one") == 0
    assert build(small_synth, out, "--frames", "3:4", *B_CONFIG) == 0
    capsys.readouterr()
    assert _shards(small_synth, out, tmp_path / "two") == 2
    err = capsys.readouterr().err
    assert "from 2 build-masks configs" in err and "frames 1-2" in err and "frame 3" in err
    assert _nothing_written(tmp_path / "two")


def test_an_edited_or_stray_mask_is_refused_naming_the_frame(small_synth, small_masks, tmp_path, capsys):
    out = _copy_run(small_masks, tmp_path)
    np.save(names.mask_path(out, SEQ, 2), np.ones((64, 128), bool))  # edited after build-masks wrote it
    assert _shards(small_synth, out, tmp_path / "shards") == 2
    err = capsys.readouterr().err
    assert "sequence 00 frame 2: mvobj_mask/: other bytes than OUT's record says" in err
    assert _nothing_written(tmp_path / "shards")


def test_the_manifest_figures_are_those_of_the_masks_packed(small_synth, small_masks, tmp_path):
    out = _copy_run(small_masks, tmp_path)
    assert _shards(small_synth, out, tmp_path / "shards") == 0
    manifest = json.loads((tmp_path / "shards" / "manifest.json").read_text())
    samples = manifest["samples"]
    for s in samples:
        pixels = int(np.load(names.mask_path(out, SEQ, s["frame_id"])).sum())
        assert s["moving_pixels"] == pixels and s["moving"] == (pixels > 0)
    assert manifest["sequences"][0]["moving_samples"] == sum(s["moving_pixels"] > 0 for s in samples)


def test_build_shards_and_build_masks_never_overlap_on_out(small_synth, small_masks, tmp_path, capsys):
    out = _copy_run(small_masks, tmp_path)
    with hold_out_lock(out):  # what build-masks holds while it writes
        assert _shards(small_synth, out, tmp_path / "shards") == 2
    err = capsys.readouterr().err
    assert f"mask folder {out} is being written by another running command" in err
    assert _nothing_written(tmp_path / "shards")
    with open(names.lock_path(out), "a+") as lock:  # what build-shards holds while it reads: a shared flock
        fcntl.flock(lock.fileno(), fcntl.LOCK_SH)
        assert build(small_synth, out) == 2
    assert "in use by another running command" in capsys.readouterr().err
