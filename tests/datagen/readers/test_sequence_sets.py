"""datagen.readers.sequence_sets: the official MonoRec split by name, expanded wherever --sequences is."""

from pathlib import Path

import pytest

from datagen.readers.sequence_sets import SEQUENCE_SETS, describe_sequence_sets, expand_sequence_sets

ROOT = Path(__file__).resolve().parents[3]


def test_the_sets_are_the_official_split():
    assert SEQUENCE_SETS == {
        "official-train": ("01", "02", "06", "08", "09", "10"),
        "official-val": ("00", "04", "05", "07"),
    }


def test_set_names_expand_in_place_and_other_names_stay():
    assert expand_sequence_sets(["official-val"]) == ["00", "04", "05", "07"]
    assert expand_sequence_sets(["03", "official-train"]) == ["03", "01", "02", "06", "08", "09", "10"]
    assert expand_sequence_sets(["00", "07"]) == ["00", "07"]
    assert expand_sequence_sets([]) == []


@pytest.mark.parametrize(
    "names, message",
    [
        (["official-val", "07"], "sequence 07 is named twice; official-val holds 00 04 05 07"),
        (["official-train", "official-train"], "sequence 01 is named twice; official-train holds"),
        (["00", "00"], "sequence 00 is named twice$"),
    ],
)
def test_a_sequence_named_twice_is_refused(names, message):
    with pytest.raises(ValueError, match=message):
        expand_sequence_sets(names)


def test_the_description_lists_each_set():
    assert describe_sequence_sets() == "official-train (01 02 06 08 09 10), official-val (00 04 05 07)"


@pytest.mark.parametrize(
    "config", sorted(p.relative_to(ROOT).as_posix() for p in (ROOT / "configs/train").rglob("*.yaml"))
)
def test_each_training_config_says_how_to_build_its_shards_from_the_split(config):
    comments = "\n".join(line for line in (ROOT / config).read_text().splitlines() if line.lstrip().startswith("#"))
    assert "--sequences official-train" in comments and "--sequences official-val" in comments
