"""Rewrite the generated key tables of docs/configuration.md and docs/training.md.

Run ``python docs/generate_config_tables.py`` after changing a config schema;
``--check`` only reports whether the tables are current (exit 1 if not).
The script sits above both packages so that ``monorec`` never imports
``datagen``: the pipeline's schema is :class:`datagen.config.PipelineConfig`,
training's is :class:`monorec.training.config.TrainConfig`.
"""

from __future__ import annotations

import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
if str(DOCS.parent) not in sys.path:
    sys.path.insert(0, str(DOCS.parent))

from base.config import markdown_reference  # noqa: E402
from datagen.config import PipelineConfig  # noqa: E402
from monorec.training.config import TrainConfig  # noqa: E402

# (file, marker, schema): the table sits between <!-- marker:start --> and <!-- marker:end -->.
TABLES = ((DOCS / "configuration.md", "schema", PipelineConfig), (DOCS / "training.md", "train-schema", TrainConfig))


def embedded_table(text: str, marker: str) -> str:
    """The table between a document's markers."""
    return text.split(f"<!-- {marker}:start -->\n")[1].split(f"<!-- {marker}:end -->")[0].strip()


def with_table(text: str, marker: str, table: str) -> str:
    """``text`` with the table between its markers replaced by ``table``."""
    head, rest = text.split(f"<!-- {marker}:start -->\n")
    _, tail = rest.split(f"<!-- {marker}:end -->")
    return f"{head}<!-- {marker}:start -->\n{table}\n<!-- {marker}:end -->{tail}"


def main(argv: list[str]) -> int:
    stale = []
    for path, marker, schema in TABLES:
        text = path.read_text()
        table = markdown_reference(schema).strip()
        if embedded_table(text, marker) == table:
            continue
        stale.append(path.name)
        if "--check" not in argv:
            path.write_text(with_table(text, marker, table))
    if stale:
        print(("stale: " if "--check" in argv else "rewrote: ") + ", ".join(stale))
    return 1 if stale and "--check" in argv else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
