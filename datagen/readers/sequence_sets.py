"""Named sets of sequences: ``--sequences official-train`` for the official MonoRec split of KITTI odometry.

The one place the sets are defined. Every ``--sequences`` option of the
``datagen`` commands expands them (:func:`expand_sequence_sets`), so a set
name stands for its sequences in any command and can be mixed with plain
names (``--sequences official-val 03``).
"""

from __future__ import annotations

from typing import Iterable

# The official MonoRec split (Wimbauer et al. 2021, section 4; the official configs'
# dataset_dir sequences): training on 01 02 06 08 09 10, validation on 00 04 05 07.
SEQUENCE_SETS: dict[str, tuple[str, ...]] = {
    "official-train": ("01", "02", "06", "08", "09", "10"),
    "official-val": ("00", "04", "05", "07"),
}


def expand_sequence_sets(names: Iterable[str]) -> list[str]:
    """Replace each set name by its sequences, in order; other names stay as they are.

    Args:
        names: sequence names and set names (:data:`SEQUENCE_SETS`).

    Returns:
        The sequence names.

    Raises:
        ValueError: a sequence would be named twice (the commands process
            each sequence once).
    """
    origin: dict[str, str] = {}  # sequence -> the name that brought it in
    for name in names:
        for sequence in SEQUENCE_SETS.get(name, (name,)):
            if sequence in origin:
                sets = [n for n in dict.fromkeys((origin[sequence], name)) if n in SEQUENCE_SETS]
                held = "".join(f"; {n} holds {' '.join(SEQUENCE_SETS[n])}" for n in sets)
                raise ValueError(f"sequence {sequence} is named twice{held}")
            origin[sequence] = name
    return list(origin)


def describe_sequence_sets() -> str:
    """``official-train (01 02 06 08 09 10), official-val (00 04 05 07)``: the sets for help texts."""
    return ", ".join(f"{name} ({' '.join(seqs)})" for name, seqs in SEQUENCE_SETS.items())
