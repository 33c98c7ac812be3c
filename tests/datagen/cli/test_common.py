"""datagen.cli.common: --sequences takes the official split by name in every command that has it."""

import pytest

from datagen.cli import build_parser

BASE = {
    "check": [],
    "build-masks": ["--out", "o"],
    "build-shards": ["--no-masks", "--out", "o"],
    "pointcloud": ["--masks", "m", "--out", "c.ply"],
}


@pytest.mark.parametrize("command", sorted(BASE))
@pytest.mark.parametrize(
    "given, expected",
    [
        (["official-train"], ["01", "02", "06", "08", "09", "10"]),
        (["official-val", "03"], ["00", "04", "05", "07", "03"]),
        (["07"], ["07"]),
    ],
)
def test_dataset_commands_expand_the_sets(command, given, expected):
    args = build_parser(command).parse_args([command, "--dataset", "d", "--sequences", *given, *BASE[command]])
    assert args.sequences == expected


def test_evaluate_expands_the_sets_and_keeps_its_default():
    parser = build_parser("evaluate")
    assert parser.parse_args(["evaluate", "--pred", "p", "--gt", "g"]).sequences is None
    args = parser.parse_args(["evaluate", "--pred", "p", "--gt", "g", "--sequences", "official-val"])
    assert args.sequences == ["00", "04", "05", "07"]


def test_a_sequence_named_twice_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exit_info:
        build_parser("check").parse_args(["check", "--dataset", "d", "--sequences", "official-val", "05"])
    assert exit_info.value.code == 2
    assert "--sequences: sequence 05 is named twice; official-val holds 00 04 05 07" in capsys.readouterr().err


def test_the_help_names_the_sets(capsys):
    with pytest.raises(SystemExit):
        build_parser("build-shards").parse_args(["build-shards", "--help"])
    assert "official-train (01 02 06 08 09 10), official-val (00 04 05 07)" in " ".join(capsys.readouterr().out.split())
