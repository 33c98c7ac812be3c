"""``OUT/report.html``: one self-contained page that shows a ``build-masks`` run at a glance.

Plain HTML with an inline style sheet and inline (base64) images: no
script, no server, no network; it opens from the file system in any browser.
Sections (each a ``<section id=...>``, present even when its data is not):

* ``run``: status, frames, wall time, where it ran;
* ``config``: the config hash, backends, device and the full recorded config;
* ``stages``: per-stage tasks (computed, cached, failed, skipped) and task / wall seconds;
* ``decisions``: instances by decision per sequence and class, failures and skips;
* ``evaluation``: the ``datagen evaluate`` figures and undecided counts, when there are any;
* ``pointcloud``: the preview of the last ``datagen pointcloud``, when there is one of this run (else: stale);
* ``previews``: at most 60 evenly spaced preview thumbnails, each linking to its full preview (last: the longest);
* ``strays`` (only when there are any): files in OUT's own folders that its record does not list;
* ``problems`` (only when there are any): files that could not be read or shown.

A section whose data has the wrong types (a damaged file) is replaced by a
note and listed among the problems: the page is always made.

It only renders: what is read from OUT is :mod:`datagen.report.contents`, and
:mod:`datagen.report.writer` writes the page.
"""

from __future__ import annotations

import base64
import html
import io
from pathlib import Path
from typing import Callable, Iterable, Optional, Sequence

from PIL import Image

from datagen.out.names import AUX_DIR, RECORD_NAME, RUN_CONFIG_NAME, RUN_REPORT_NAME, SEQUENCES_DIR, SUMMARY_NAME
from datagen.report.contents import DECISIONS, ReportContents

THUMB_WIDTH = 150  # pixels
JPEG_QUALITY = 80
CLOUD_WIDTH = 1280  # the point-cloud preview is shown at most this wide
MAX_LISTED = 50  # problems and stray files listed on the page
STAGE_COLUMNS = ("tasks", "computed", "cached", "failed", "skipped")
FIGURES = (
    ("precision", "pixel precision"),
    ("recall", "pixel recall"),
    ("iou", "pixel IoU"),
    ("instance_recall", "moving recall"),
    ("parked_rejection", "parked rejection"),
    ("instance_recall_all", "moving recall (all sizes)"),
    ("parked_rejection_all", "parked rejection (all sizes)"),
)
STYLE = """
body { font-family: sans-serif; margin: 1.5em; color: #222; background: #fafafa; }
h1 { font-size: 1.5em; } h2 { font-size: 1.2em; border-bottom: 1px solid #ccc; padding-bottom: 0.2em; }
table { border-collapse: collapse; margin: 0.5em 0; } td, th { border: 1px solid #ccc; padding: 0.2em 0.6em; }
th { background: #eee; } td.n { text-align: right; font-variant-numeric: tabular-nums; }
.ok { color: #060; font-weight: bold; } .failed, .interrupted { color: #a00; font-weight: bold; }
.strip { display: flex; flex-wrap: wrap; gap: 6px; } .strip figure { margin: 0; font-size: 0.75em; text-align: center; }
.strip img { display: block; border: 1px solid #999; } .missing { color: #777; font-style: italic; }
pre { background: #fff; border: 1px solid #ddd; padding: 0.5em; max-height: 30em; overflow: auto; font-size: 0.8em; }
"""


def esc(value: object) -> str:
    """``value`` as text safe inside HTML (attributes included)."""
    return html.escape(str(value), quote=True)


def _table(head: Sequence[str], rows: Iterable[Sequence[object]], numeric_from: int = 1) -> str:
    out = ["<table>", "<tr>" + "".join(f"<th>{esc(h)}</th>" for h in head) + "</tr>"]
    for row in rows:
        cells = [f"<td{' class=n' if i >= numeric_from else ''}>{esc(v)}</td>" for i, v in enumerate(row)]
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


def _missing(text: str) -> str:
    return f'<p class="missing">{esc(text)}</p>'


def _fmt(value: Optional[float], digits: int = 3) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def _data_uri(path: Path, width: int) -> str:
    """A JPEG data URI of the image at ``path``, at most ``width`` pixels wide."""
    with Image.open(path) as img:
        img = img.convert("RGB")
        if img.width > width:
            img = img.resize((width, max(1, round(img.height * width / img.width))), Image.BILINEAR)
        buf = io.BytesIO()
        img.save(buf, format="JPEG", quality=JPEG_QUALITY)
    return "data:image/jpeg;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def _section(name: str, title: str, body: str) -> str:
    return f'<section id="{name}">\n<h2>{esc(title)}</h2>\n{body}\n</section>'


def _run(c: ReportContents) -> str:
    r, s = c.run_report or {}, c.summary or {}
    if not r and not s:
        return _missing(f"no {RUN_REPORT_NAME} or {SUMMARY_NAME}: build-masks has not finished a run into this folder")
    status = r.get("status") or s.get("info", {}).get("status", "?")
    rows = [
        ("status", f'<span class="{esc(status)}">{esc(status)}</span>'),
        ("started", esc(r.get("started", "-"))),
        ("frames planned / written", f"{esc(r.get('frames', '-'))} / {esc(s.get('frames', '-'))}"),
        ("wall seconds", esc(r.get("wall_s", "-"))),
        ("frames per second", esc(r.get("frames_per_s", "-"))),
        ("ran on", esc(r.get("cluster", "-"))),
    ]
    return "<table>" + "".join(f"<tr><th>{k}</th><td>{v}</td></tr>" for k, v in rows) + "</table>"


def _config(c: ReportContents) -> str:
    info = (c.summary or {}).get("info", {})
    backends = ", ".join(f"{k}: {v}" for k, v in sorted(info.get("backends", {}).items())) or "-"
    parts = [
        _table(
            ("item", "value"),
            [("config hash", c.config_hash or "-"), ("backends", backends), ("device", info.get("device", "-"))],
            numeric_from=9,
        )
    ]
    if c.config_text is None:
        parts.append(_missing(f"no {RUN_CONFIG_NAME} in this folder (a run of an older version)"))
    else:
        parts.append(
            f"<details><summary>the full config ({RUN_CONFIG_NAME})</summary><pre>{esc(c.config_text)}</pre></details>"
        )
    return "\n".join(parts)


def _stages(c: ReportContents) -> str:
    if not c.stages:
        return _missing(f"no {RUN_REPORT_NAME}: no stage statistics")
    rows = [
        (
            name,
            *(s.get(k, 0) for k in STAGE_COLUMNS),
            _fmt(s.get("task_s"), 2),
            _fmt(s.get("wall_s"), 2),
            _fmt(c.task_seconds_per_frame(name)),
        )
        for name, s in c.stages.items()
    ]
    return _table(("stage", *STAGE_COLUMNS, "task s", "wall s", "task s per frame"), rows)


def _decisions(c: ReportContents) -> str:
    if not c.decisions:
        return _missing(f"no aux records ({SEQUENCES_DIR}/<seq>/{AUX_DIR}/*.json)")
    rows = []
    for (seq, cls), counts in sorted(c.decisions.items()):
        rows.append((seq, cls, *(counts.get(d, 0) for d in DECISIONS), sum(counts.values())))
    for seq in sorted({s for s, _ in c.decisions}):
        total = [sum(v.get(d, 0) for (s, _), v in c.decisions.items() if s == seq) for d in DECISIONS]
        rows.append((seq, f"all ({c.frames.get(seq, 0)} frames)", *total, sum(total)))
    parts = [_table(("sequence", "class", *DECISIONS, "instances"), rows, numeric_from=2)]
    for key, what in (("failures", "failed"), ("skipped", "skipped")):
        items = (c.summary or {}).get(key, [])
        if items:
            lines = "".join(
                f"<li>{esc(p['sequence'])}/{esc(p['frame_id'])} ({esc(p['stage'])}): {esc(p['error'])}</li>"
                for p in items[:50]
            )
            parts.append(f"<p>{len(items)} frame(s) {what}:</p><ul>{lines}</ul>")
    return "\n".join(parts)


def _previews(c: ReportContents) -> str:
    if not c.thumbnails:
        return _missing("no previews (export.previews is off, or no frame was written)")
    figures = []
    for seq, frame_id, path in c.thumbnails:
        href = path.relative_to(c.out).as_posix() if path.is_relative_to(c.out) else path.resolve().as_uri()
        label = f"{seq}/{frame_id:06d}"
        try:
            uri = _data_uri(path, THUMB_WIDTH)
        except (OSError, ValueError) as exc:  # a damaged preview must not cost the page
            c.problems.append(f"{path}: cannot read the preview: {exc}")
            continue
        figures.append(
            f'<figure><a href="{esc(href)}"><img src="{uri}" alt="{esc(label)}" '
            f'width="{THUMB_WIDTH}"></a><figcaption>{esc(label)}</figcaption></figure>'
        )
    head = f"<p>{len(c.thumbnails)} of {len(c.previews)} previews, evenly spaced; click one for the full preview.</p>"
    return head + '\n<div class="strip">\n' + "\n".join(figures) + "\n</div>"


def _evaluation(c: ReportContents) -> str:
    if c.evaluation is None:
        return _missing(
            "no figures: pass --gt DIR to datagen report (or save datagen evaluate --json into this folder)"
        )
    blocks = [(s, b) for s, b in c.evaluation.get("sequences", {}).items()] + [("overall", c.evaluation["overall"])]
    rows = [(name, b["counts"]["frames"], *(_fmt(b["figures"].get(key)) for key, _ in FIGURES)) for name, b in blocks]
    size = c.evaluation.get("min_pixels", 1)
    note = f"<p>{esc(c.evaluation_source)}; instance figures for instance-frames of at least {esc(size)} pixels.</p>"
    return note + _table(("sequence", "frames", *(label for _, label in FIGURES)), rows) + _undecided(blocks, size)


def _undecided(blocks: list[tuple[str, dict]], size: object) -> str:
    """The undecided instance-frames per sequence and overall, and how many of them the GT calls moving.

    Evaluations without decision counts (files saved before they existed, or
    runs without aux records) give a line saying so: an undecided count of 0
    would claim what nobody counted.
    """
    counted = [(name, b["counts"]) for name, b in blocks if b["counts"].get("decision_frames")]
    if not counted:
        return _missing("no undecided counts: the evaluation read no per-instance decisions (aux/<frame>.json)")
    rows = []
    for name, n in counted:
        share = n["undecided"] / n["instances"] if n.get("instances") else None
        no_gt = n["undecided"] - n["undecided_moving"] - n["undecided_parked"]
        row = (n["instances"], n["undecided"], _fmt(share), n["undecided_moving"], n["undecided_parked"], no_gt)
        rows.append((name, *row, n.get("undecided_all", "-"), n.get("undecided_moving_all", "-")))
    head = (
        "sequence",
        "instance-frames",
        "undecided",
        "share",
        "of them GT moving",
        "GT parked",
        "no GT instance",
        "undecided (all sizes)",
        "GT moving (all sizes)",
    )
    note = (
        f"<p>Undecided instance-frames of at least {esc(size)} pixels: not in the mask, no moving ratio on them "
        "or their track; they train as static unless export.ignore_mask writes them.</p>"
    )
    return note + _table(head, rows)


def _pointcloud(c: ReportContents) -> str:
    if c.cloud is None:
        return _missing("no point cloud: run datagen pointcloud --masks OUT ... --preview cloud.png")
    r = c.cloud
    frames = r.get("frames") or ["-", "-"]
    facts = _table(
        ("item", "value"),
        [
            ("cloud", r.get("ply")),
            ("sequence, frames", f"{r.get('sequence')}: {frames[0]}-{frames[-1]} ({r.get('frame_count')} keyframes)"),
            ("points", f"{r.get('points')} written of {r.get('offered')} kept"),
            ("options", ", ".join(f"{k} {v}" for k, v in sorted(r.get("options", {}).items()))),
        ],
        numeric_from=9,
    )
    if c.cloud_stale:  # a cloud of another run must not pass for this one's
        return facts + f'<p class="failed">stale: {esc(c.cloud_stale)}</p>'
    if c.cloud_preview is None:
        return facts + _missing("no preview image (run datagen pointcloud with --preview)")
    try:
        uri = _data_uri(c.cloud_preview, CLOUD_WIDTH)
    except (OSError, ValueError) as exc:
        c.problems.append(f"{c.cloud_preview}: cannot read the point-cloud preview: {exc}")
        return facts
    img = f'<img src="{uri}" alt="point-cloud preview" style="max-width:100%">'
    return facts + f"\n<p>{img}</p>"


def _strays(c: ReportContents) -> str:
    items = "".join(f"<li>{esc(name)}</li>" for name in c.strays[:MAX_LISTED])
    more = f"<p>and {len(c.strays) - MAX_LISTED} more</p>" if len(c.strays) > MAX_LISTED else ""
    note = (
        f"<p>{len(c.strays)} file(s) in the folders build-masks owns that {RECORD_NAME} does not list: kept, "
        "and ignored by datagen pointcloud and build-shards.</p>"
    )
    return note + f"<ul>{items}</ul>" + more


def _guarded(c: ReportContents, name: str, title: str, body: Callable[[ReportContents], str]) -> str:
    """A section; one whose data has the wrong types (a damaged file) says so, and the page is still made."""
    try:
        text = body(c)
    except (AttributeError, KeyError, TypeError, ValueError, IndexError) as exc:
        c.problems.append(f"the {name} section could not be shown (a damaged file in OUT?): {exc!r}")
        text = _missing("could not be shown: see the problems at the end")
    return _section(name, title, text)


def render_page(c: ReportContents) -> str:
    """The HTML text of the report."""
    title = f"build-masks run: {c.out.resolve()}"
    sections = [
        _guarded(c, "run", "Run", _run),
        _guarded(c, "config", "Config", _config),
        _guarded(c, "stages", "Stages: tasks and times", _stages),
        _guarded(c, "decisions", "Instance decisions per sequence and class", _decisions),
        _guarded(c, "evaluation", "Against the ground truth", _evaluation),
        _guarded(c, "pointcloud", "Static point cloud", _pointcloud),
        _guarded(c, "previews", "Previews", _previews),
    ]
    if c.strays:
        sections.append(_section("strays", "Files OUT's record does not list", _strays(c)))
    if c.problems:
        items = "".join(f"<li>{esc(p)}</li>" for p in c.problems[:MAX_LISTED])
        sections.append(_section("problems", "Files that could not be read", f"<ul>{items}</ul>"))
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        f"<title>{esc(title)}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n"
        f"<h1>{esc(title)}</h1>\n" + "\n".join(sections) + "\n</body>\n</html>\n"
    )
