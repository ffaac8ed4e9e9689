"""The paper's reported figures (shared/reference/paper_results.yaml), for side-by-side tables."""

from __future__ import annotations

from pathlib import Path

import yaml


def paper_results(path: str | Path) -> dict:
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(
            f"paths.paper_results={str(path)!r} does not exist: it should point at "
            "shared/reference/paper_results.yaml"
        )
    return yaml.safe_load(path.read_text())
