"""Perturbation directions Δ: n mutually independent zero-mean coordinates (paper Sec. 3.1)."""

from __future__ import annotations

import numpy as np

from gfpas.es.config import Noise


def _random_signed_scale(rng: np.random.Generator, count: int, scale: float) -> np.ndarray:
    """`count` independent draws of ±scale as float32, from one random bit each."""
    bits = np.unpackbits(np.frombuffer(rng.bytes((count + 7) // 8), dtype=np.uint8))[:count]
    out = bits.astype(np.float32)
    out *= np.float32(-2.0 * scale)
    out += np.float32(scale)
    return out


def sample(
    noise: Noise, scale: float, rng: np.random.Generator, shape: tuple[int, int]
) -> np.ndarray:
    """Draw a float32 array of perturbation coordinates.

    Laplace(0, b) is drawn as ±b times Exp(1): numpy's own `laplace` only returns float64 and
    takes about four times as long (see benchmarks/es_engine.py).
    """
    count = int(np.prod(shape))
    if noise is Noise.gaussian:
        out = rng.standard_normal(count, dtype=np.float32)
        out *= np.float32(scale)
    elif noise is Noise.laplace:
        out = rng.standard_exponential(count, dtype=np.float32)
        out *= _random_signed_scale(rng, count, scale)
    elif noise is Noise.rademacher:
        out = _random_signed_scale(rng, count, scale)
    else:  # pragma: no cover - exhaustive over the enum
        raise ValueError(f"unknown noise {noise!r}")
    return out.reshape(shape)


def second_moment(noise: Noise, scale: float) -> float:
    """E[Δᵢ²], the normaliser of the Salimans-style estimator."""
    if noise is Noise.laplace:
        return 2.0 * scale**2
    if noise in (Noise.gaussian, Noise.rademacher):
        return scale**2
    raise ValueError(f"unknown noise {noise!r}")  # pragma: no cover


class NoiseTable:
    """One seeded float32 table of `size` noise coordinates (Salimans et al. 2017).

    A direction is the slice table[offset : offset + dim], so an iteration draws K offsets
    instead of K·dim coordinates, and a worker that builds (or maps) the same table needs only
    offsets to form any candidate. The table is a function of (noise, scale, size, seed), so
    it is rebuilt, not checkpointed.
    """

    def __init__(self, noise: Noise, scale: float, size: int, seed: int) -> None:
        # What rebuilds the same table in another process: NoiseTable(*key).
        self.key = (Noise(noise).value, float(scale), int(size), int(seed))
        rng = np.random.Generator(np.random.PCG64(seed))
        self.values = sample(Noise(noise), scale, rng, (size,))
        self.values.flags.writeable = False

    def __len__(self) -> int:
        return int(self.values.size)

    def offsets(self, rng: np.random.Generator, count: int, dim: int) -> np.ndarray:
        """`count` uniform start offsets of `dim`-long slices."""
        return rng.integers(0, len(self) - dim + 1, size=count)

    def directions(self, offsets: np.ndarray, dim: int) -> list[np.ndarray]:
        """The read-only slices at `offsets` (views: nothing is copied)."""
        return [self.values[int(o) : int(o) + dim] for o in offsets]
