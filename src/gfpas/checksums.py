"""A checksum beside every checkpoint, checked before the checkpoint is used.

A checkpoint damaged on disk often still loads: torch and numpy read flipped bytes as weights
without complaint (a behavioural cloning resumed from one finished with a test MSE of 1.9e12).
So every checkpoint `<file>` is written with `<file>.sha256` beside it, in sha256sum's format
(`sha256sum -c` checks it too), and is read only through :func:`read_checked`, which refuses a
file that does not match it, naming the file and what to do.

The checkpoint and its checksum are two files, each replaced atomically, one after the other.
So that a process killed between the two never leaves a whole checkpoint that fails its check,
the new digest is listed beside the old ones before the checkpoint is replaced, and the old
ones are dropped after.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from gfpas.atomic import atomic_write_bytes, atomic_write_text

SUFFIX = ".sha256"


class DamagedCheckpointError(RuntimeError):
    """A checkpoint that does not match its checksum, or has none."""


def checksum_path(path: Path) -> Path:
    return path.with_name(path.name + SUFFIX)


def _listed(path: Path) -> list[str]:
    """The digests `path`'s checksum file lists (none if it has none)."""
    try:
        text = checksum_path(path).read_text()
    except FileNotFoundError:
        return []
    return [line.split()[0] for line in text.splitlines() if line.strip()]


def _write_listed(path: Path, digests: list[str]) -> None:
    atomic_write_text(checksum_path(path), "".join(f"{d}  {path.name}\n" for d in digests))


def write_checked(path: Path, data: bytes) -> None:
    """Replace `path` with `data` atomically, and its checksum file with the digest of `data`."""
    path = Path(path)
    digest = hashlib.sha256(data).hexdigest()
    # While the checkpoint is replaced either version is the one on disk: both are listed.
    _write_listed(path, [digest, *(d for d in _listed(path) if d != digest)])
    atomic_write_bytes(path, data)
    _write_listed(path, [digest])


def read_checked(path: Path, remedy: str) -> bytes:
    """`path`'s content, once it matches its checksum; DamagedCheckpointError naming the file
    and saying `remedy` (what to do) if it does not, or has no checksum."""
    path = Path(path)
    data = path.read_bytes()
    listed = _listed(path)
    if not listed:
        raise DamagedCheckpointError(
            f"checkpoint {path} has no checksum ({checksum_path(path).name} beside it), so a "
            f"damaged file cannot be told from a whole one; {remedy}"
        )
    if hashlib.sha256(data).hexdigest() not in listed:
        raise DamagedCheckpointError(
            f"checkpoint {path} does not match its checksum in {checksum_path(path)}: it was "
            f"damaged after it was written; {remedy}"
        )
    return data
