"""The one progress bar of the training tools: tqdm on stderr, disabled on request."""

from __future__ import annotations

import sys
from typing import Any

from tqdm import tqdm


def progress_bar(total: int, desc: str, enabled: bool) -> Any:
    """A tqdm bar of ``total`` steps on stderr (a silent one when not ``enabled``)."""
    return tqdm(total=total, desc=desc, file=sys.stderr, disable=not enabled, leave=False)
