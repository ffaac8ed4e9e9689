"""The git commit a run was made from."""

from __future__ import annotations

import subprocess
from pathlib import Path

_SOURCE = Path(__file__).resolve().parent
# What the study writes into the checkout (make reproduce-tables rewrites the tracked report
# and its timings as it goes): not a change to the code a run was made from.
OUTPUTS = "docs/report"


def git_commit(root: str | Path = _SOURCE) -> tuple[str, bool]:
    """(commit sha, whether tracked files other than the study's outputs (OUTPUTS) differ from
    it) of the checkout holding `root` (default: gfpas's own source, wherever runs write);
    ("unknown", False) outside git."""
    try:
        sha = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            [
                "git",
                "status",
                "--porcelain",
                "--untracked-files=no",
                "--",
                ":(top)",
                f":(top,exclude){OUTPUTS}",
            ],
            cwd=root,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown", False
    return sha, bool(dirty)


def is_tracked(path: str | Path) -> bool:
    """Whether git tracks file `path` in its checkout; True where git cannot tell (no git, no
    checkout): callers ask to protect shipped files, and err on the side of protecting."""
    path = Path(path)
    try:
        listed = subprocess.run(
            ["git", "ls-files", "--", path.name],
            cwd=path.parent,
            capture_output=True,
            text=True,
            check=True,
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        return True
    return bool(listed.strip())
