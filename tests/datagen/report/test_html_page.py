"""The run report page (datagen/report/html_page.py, contents.py, writer.py), its structure checked with html.parser.

The OUT folders are written here with the output layout's own writers:
two sequences, 100 previews, a run report, a saved evaluation and a point-cloud record.
"""

from __future__ import annotations

import json
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from base.config import config_hash
from datagen.config import load_pipeline_config
from datagen.masks.evaluation import GT_FORMAT, Counts, MaskEvaluation
from datagen.out import aux_files, names
from datagen.out.cloud_record import RECORD_SCHEMA_VERSION
from datagen.out.evaluation_file import saved_evaluation
from datagen.out.run_config import record_config
from datagen.out.summary import RunSummary, write_summary
from datagen.report.contents import MAX_THUMBNAILS, evenly_spaced, read_contents
from datagen.report.html_page import render_page
from datagen.report.writer import finish_run, write_report
from datagen.stages.types import InstanceRecord, MatchResult
from monorec.cloud_preview import write_preview

SECTIONS = ["run", "config", "stages", "decisions", "evaluation", "pointcloud", "previews"]
EMBEDDED = ("script", "link", "iframe", "object", "embed")  # nothing that could fetch or run anything


class Page(HTMLParser):
    """Collects what the structure tests look at."""

    def __init__(self, text: str):
        super().__init__()
        self.sections, self.images, self.links, self.tags, self.text = [], [], [], [], []
        self._stack = []
        self.feed(text)

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.tags.append(tag)
        if tag == "section":
            self.sections.append(a["id"])
        if tag == "img":
            self.images.append((self.sections[-1], a["src"], a.get("alt")))
        if tag == "a":
            self.links.append((self.sections[-1], a["href"]))

    def handle_data(self, data):
        if data.strip():
            self.text.append(data.strip())


def record(i, cls, decision):
    return InstanceRecord(i, cls, 1.0, 100, 90, 0.5, None, None, 0.5, decision, 45)


def fake_run(out: Path, frames: int = 100) -> dict:
    """A build-masks output: sequences 00 (``frames`` frames) and 01 (3), with decisions and previews."""
    decisions = {("00", "car"): {"moving": 0, "static": 0}, ("01", "pedestrian"): {"undecided": 0}}
    for seq, n, cls, choices in (("00", frames, "car", ("moving", "static")), ("01", 3, "pedestrian", ("undecided",))):
        for f in range(n):
            recs = tuple(record(j, cls, choices[(f + j) % len(choices)]) for j in range(2))
            for r in recs:
                decisions[(seq, cls)][r.decision] += 1
            aux_files.write_aux(out, seq, f, MatchResult(np.zeros((4, 8), bool), recs), None, None)
            preview = np.full((12, 20, 3), f % 256, np.uint8)
            aux_files.write_preview(out, seq, f, preview)
    summary = RunSummary(frames=frames + 3)
    summary.info.update(status="ok", config_hash="abc123", backends={"depth": "classical"}, device="cpu")
    summary.add_seconds("depth", 12.5)
    write_summary(out, summary)
    stages = {
        "depth": {"tasks": 103, "computed": 100, "cached": 3, "failed": 0, "skipped": 0, "task_s": 12.5, "wall_s": 13}
    }
    (out / "run-report.json").write_text(json.dumps({"status": "ok", "frames": frames + 3, "stages": stages}))
    return decisions


@pytest.fixture(scope="module")
def full_run(tmp_path_factory):
    tmp_path = tmp_path_factory.mktemp("report")
    out = tmp_path / "out"
    decisions = fake_run(out)
    cfg = load_pipeline_config(None, ["data.target_size=[64,128]"])
    record_config(out, cfg)
    evaluation = {
        "gt_format": GT_FORMAT,
        "min_pixels": 256,
        "sequences": {},
        "overall": {
            "figures": {
                "precision": 0.91,
                "recall": 0.82,
                "iou": 0.75,
                "instance_recall": 0.9,
                "parked_rejection": None,
            },
            "counts": {"frames": 7},
        },
    }
    (out / "my-figures.json").write_text(json.dumps(evaluation))
    preview = write_preview(tmp_path / "cloud.png", np.full((30, 60, 3), 200, np.uint8))
    cloud = {
        "schema_version": RECORD_SCHEMA_VERSION,
        "sequence": "00",
        "frames": [0, 99],
        "frame_count": 100,
        "points": 1234,
        "offered": 1300,
        "ply": str(tmp_path / "c.ply"),
        "preview": str(preview),
        "options": {},
        "config_hash": "abc123",  # made from the run shown (the summary's hash): not stale
    }
    names.cloud_record_path(out).write_text(json.dumps(cloud))
    return out, decisions, cfg


def test_every_section_is_there_and_self_contained(full_run):
    out, decisions, cfg = full_run
    path = write_report(out)
    assert path == out / "report.html"
    page = Page(path.read_text())
    assert page.sections == SECTIONS
    assert not set(EMBEDDED) & set(page.tags)
    assert all(src.startswith("data:image/") for _, src, _ in page.images)
    text = " ".join(page.text)
    assert "abc123" in text and config_hash(cfg) in text  # the summary's hash and the recorded config
    assert "0.910" in text and "0.750" in text and "my-figures.json" in text  # the saved evaluation
    assert "1234 written of 1300 kept" in text
    assert "no undecided counts" in text  # the saved figures carry no decision counts: none are claimed
    assert [alt for sec, _, alt in page.images if sec == "pointcloud"] == ["point-cloud preview"]
    # At most 60 thumbnails, evenly spaced over all previews, each linking to its full preview in OUT.
    thumbs = [alt for sec, _, alt in page.images if sec == "previews"]
    assert len(thumbs) == MAX_THUMBNAILS and thumbs[0] == "00/000000" and thumbs[-1] == "01/000002"
    links = [href for sec, href in page.links if sec == "previews"]
    assert len(links) == MAX_THUMBNAILS and all((out / href).is_file() for href in links)
    assert not any("://" in href for _, href in page.links)


def test_decisions_per_class_and_sequence(full_run):
    out, decisions, _ = full_run
    contents = read_contents(out)
    assert {k: dict(v) for k, v in contents.decisions.items()} == decisions
    assert contents.frames == {"00": 100, "01": 3}
    text = " ".join(Page(render_page(contents)).text)
    assert "all (100 frames)" in text and "all (3 frames)" in text


def test_an_empty_folder_still_gets_every_section(tmp_path):
    page = Page(write_report(tmp_path).read_text())
    assert page.sections == SECTIONS and page.images == []
    text = " ".join(page.text)
    assert "no run-report.json" in text and "no point cloud" in text and "no figures" in text


def test_a_damaged_preview_is_listed_not_fatal(tmp_path):
    fake_run(tmp_path, frames=3)
    names.preview_path(tmp_path, "00", 1).write_bytes(b"not a png")
    page = Page(write_report(tmp_path).read_text())
    assert page.sections == SECTIONS + ["problems"]
    assert len([1 for sec, _, _ in page.images if sec == "previews"]) == 5


def test_finish_run_records_the_config_then_the_page(tmp_path):
    cfg = load_pipeline_config(None, ["data.target_size=[64,128]"])
    path = finish_run(tmp_path, cfg)
    assert (tmp_path / "run-config.yaml").is_file() and "the full config" in path.read_text()


def test_evenly_spaced_and_saved_evaluation(tmp_path):
    assert evenly_spaced(list(range(5)), 60) == list(range(5))
    picked = evenly_spaced(list(range(1000)), 60)
    assert len(picked) == 60 and picked[0] == 0 and picked[-1] == 999
    assert max(np.diff(picked)) - min(np.diff(picked)) <= 1
    assert saved_evaluation(tmp_path) == (None, "")
    (tmp_path / "other.json").write_text('{"a": 1}')
    (tmp_path / "bad.json").write_text("{")
    assert saved_evaluation(tmp_path) == (None, "")


def test_the_evaluation_shows_the_undecided_counts(tmp_path):
    counts = Counts(frames=4, decision_frames=4, instances=50, undecided=10, undecided_moving=3, undecided_parked=6)
    counts.instances_all, counts.undecided_all, counts.undecided_moving_all = 70, 25, 8
    evaluation = MaskEvaluation(sequences={"00": counts}, min_pixels=20).to_json()
    contents = read_contents(tmp_path, (evaluation, "given"))
    page = Page(render_page(contents))
    cells = page.text[page.text.index("GT moving (all sizes)") + 1 :]
    # sequence 00, then overall: instance-frames, undecided, share, GT moving, GT parked, no GT instance, all sizes.
    assert cells[:9] == ["00", "50", "10", "0.200", "3", "6", "1", "25", "8"]
    assert cells[9:18] == ["overall", "50", "10", "0.200", "3", "6", "1", "25", "8"]
    assert "Undecided instance-frames of at least 20 pixels" in " ".join(page.text)
