"""Where the shared data lives: beside the checkout (``../shared``), or where ``MONOREC_SHARED`` points.

Tests import the paths from here, not from a conftest: pytest registers every
folder's conftest under the one name ``conftest``, so ``from conftest import``
picks whichever was loaded first.
"""

from __future__ import annotations

import os
from pathlib import Path

SHARED = Path(os.environ.get("MONOREC_SHARED", Path(__file__).resolve().parents[3] / "shared"))
KITTI_EXAMPLE = SHARED / "data" / "kitti_example"
REFERENCE = SHARED / "reference"
