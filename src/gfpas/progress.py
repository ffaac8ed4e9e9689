"""A periodic progress line (rate and ETA) for long loops, written through `logging`."""

from __future__ import annotations

import logging
import time
from datetime import timedelta


class ProgressLine:
    def __init__(
        self,
        total: int,
        desc: str,
        every_s: float = 5.0,
        logger: logging.Logger | None = None,
        start: int = 0,
    ) -> None:
        self.total = total
        self.desc = desc
        self.every_s = every_s
        self.log = logger or logging.getLogger("gfpas.progress")
        self._start_count = start
        self._t0 = time.perf_counter()
        self._last = float("-inf")

    def update(self, done: int, **fields: float | int | str) -> None:
        now = time.perf_counter()
        if now - self._last < self.every_s and done < self.total:
            return
        self._last = now
        elapsed = now - self._t0
        rate = (done - self._start_count) / elapsed if elapsed > 0 else 0.0
        remaining = max(self.total - done, 0)
        eta = timedelta(seconds=round(remaining / rate)) if rate > 0 else "?"
        extras = " ".join(
            f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in fields.items()
        )
        pct = 100.0 * done / self.total if self.total else 100.0
        self.log.info(
            "%s %d/%d (%.1f%%) %.2f/s ETA %s %s",
            self.desc,
            done,
            self.total,
            pct,
            rate,
            eta,
            extras,
        )
