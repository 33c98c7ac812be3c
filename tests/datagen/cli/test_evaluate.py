"""`datagen evaluate`: table and JSON for a build-masks run against `datagen synth` ground truth."""

import json

from helpers.mask_cli import FRAMES

from datagen.cli import main


def test_evaluate_prints_table_and_writes_json(small_masks, small_synth, tmp_path, capsys):
    run, dataset = small_masks, small_synth
    report = tmp_path / "eval.json"
    assert (
        main(["evaluate", "--pred", str(run), "--gt", str(dataset), "--json", str(report), "--min-pixels", "20"]) == 0
    )
    out = capsys.readouterr().out
    assert "precision" in out and "IoU" in out and "overall" in out and "(all)" in out
    doc = json.loads(report.read_text())
    assert doc["min_pixels"] == 20 and doc["sequences"]["00"]["counts"]["frames"] == FRAMES
    figures = doc["overall"]["figures"]
    assert set(figures) >= {
        "precision",
        "recall",
        "iou",
        "instance_recall",
        "parked_rejection",
        "instance_recall_all",
        "parked_rejection_all",
        "undecided_share",
        "undecided_share_all",
    }


def test_evaluate_counts_the_undecided_instance_frames(small_masks, small_synth, tmp_path, capsys):
    run, dataset = small_masks, small_synth
    report = tmp_path / "eval.json"
    assert main(["evaluate", "--pred", str(run), "--gt", str(dataset), "--json", str(report)]) == 0
    out = capsys.readouterr().out
    counts = json.loads(report.read_text())["overall"]["counts"]
    assert counts["decision_frames"] == FRAMES and counts["instances"] > 0
    # every record of the files backend is a GT instance: undecided ones are GT moving or parked
    assert counts["undecided"] == counts["undecided_moving"] + counts["undecided_parked"]
    undecided = sum(
        r["decision"] == "undecided"
        for p in sorted((run / "sequences" / "00" / "aux").glob("*.json"))
        for r in json.loads(p.read_text())["instances"]
    )
    assert counts["undecided"] == undecided
    assert f"undecided instance-frames: {undecided} of {counts['instances']}" in out


def test_evaluate_bad_input_exits_2(small_synth, tmp_path, capsys):
    dataset = small_synth
    assert main(["evaluate", "--pred", str(tmp_path / "none"), "--gt", str(dataset)]) == 2
    assert "no predicted masks" in capsys.readouterr().err
