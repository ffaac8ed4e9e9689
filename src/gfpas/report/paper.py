"""The paper's reported figures (shared/reference/paper_results.yaml), for side-by-side tables."""

from __future__ import annotations

import logging
from pathlib import Path

import yaml

log = logging.getLogger(__name__)


def paper_results(path: str | Path) -> dict:
    """The paper's figures, or {} (with a warning) when the file is not there: a checkout
    without shared/ beside it still gets its own figures, with the paper's columns empty."""
    path = Path(path)
    if not path.exists():
        log.warning(
            "paths.paper_results=%r does not exist (it should point at "
            "shared/reference/paper_results.yaml): the paper's columns stay empty",
            str(path),
        )
        return {}
    return yaml.safe_load(path.read_text())
