"""A cheap stand-in for child training, for benchmarking the search strategies: R1 is a fixed
random smooth function of the architecture, so a strategy's result depends on how it searches,
not on the noise of training children, and hundreds of evaluations take milliseconds.

An architecture is embedded layer slot by layer slot (slot i = its i-th layer, conv layers
first): whether the slot holds a layer, whether it is fc, and each hyper-parameter's option as
its position in the space's list, scaled to [0, 1] (0 where the slot's layer has no such
hyper-parameter). The validation loss is 0.06·exp(0.25·z(x)) with z a draw of a zero-mean,
unit-variance Gaussian process over that embedding (random Fourier features of an RBF kernel):
half a sum of per-slot functions (each layer's choices count on their own), half a function of
the whole embedding (layers interact). Neighbouring options of a hyper-parameter give close
losses, unrelated architectures unrelated ones: a child one mutation away from another
(gfpas.search.loop.mutate) correlates 0.69 with it in log loss. Over Table 1's children that
fit PilotNet's budget (about 1 in 10 of random search's draws; the rest collapse or are over
it) the loss has median 0.051, 5-95 % range 0.032-0.076 and sd 0.013, the range of the quick
preset's trained children. The paper's reward, penalties and parameter budget apply as for
trained children (:func:`gfpas.search.evaluate.score`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from gfpas.models.arch import ArchSpec
from gfpas.models.space import SearchSpace
from gfpas.search import grammar
from gfpas.search.evaluate import Evaluation, R1Result, penalty, score
from gfpas.search.reward import RewardConfig

# Fourier features per slot function and for the joint function.
SLOT_FEATURES = 64
JOINT_FEATURES = 512
# RBF length scale in embedding units: one step of a 6-option list moves 0.2 (correlation
# 0.92), the list's whole range moves 1 (correlation 0.14).
LENGTH_SCALE = 0.5
BASE_LOSS = 0.06
LOG_SPREAD = 0.25


class _RandomFunction:
    """z(x) ≈ a draw of a GP with kernel exp(−|x − x'|² / 2ℓ²), unit variance."""

    def __init__(self, rng: np.random.Generator, dim: int, features: int) -> None:
        self.frequencies = rng.normal(0.0, 1.0 / LENGTH_SCALE, (features, dim))
        self.phases = rng.uniform(0.0, 2 * math.pi, features)
        self.amplitudes = rng.normal(0.0, math.sqrt(2.0 / features), features)

    def __call__(self, x: np.ndarray) -> float:
        return float(self.amplitudes @ np.cos(self.frequencies @ x + self.phases))


class SurrogateEvaluator:
    """An :class:`~gfpas.search.evaluate.Evaluator` over `space` whose R1 is the surrogate of
    `seed`; a child seen before by this evaluator is a cache hit, as in the child cache."""

    def __init__(self, space: SearchSpace, cfg: RewardConfig, seed: int) -> None:
        self.space = space
        self.cfg = cfg
        self.slots = grammar.max_depth(space)
        self.conv_keys = grammar.CONV_KEYS
        self.fc_keys = grammar.FC_KEYS
        self.slot_dim = 2 + len(self.conv_keys) + len(self.fc_keys)
        rng = np.random.default_rng(seed)
        self.per_slot = [
            _RandomFunction(rng, self.slot_dim, SLOT_FEATURES) for _ in range(self.slots)
        ]
        self.joint = _RandomFunction(rng, self.slot_dim * self.slots, JOINT_FEATURES)
        self.seen: set[str] = set()

    def embed(self, spec: ArchSpec) -> np.ndarray:
        x = np.zeros((self.slots, self.slot_dim))
        layers = [("conv", layer) for layer in spec.conv] + [("fc", layer) for layer in spec.fc]
        for slot, (kind, layer) in enumerate(layers):
            x[slot, 0] = 1.0
            x[slot, 1] = float(kind == "fc")
            keys = self.conv_keys if kind == "conv" else self.fc_keys
            first = 2 if kind == "conv" else 2 + len(self.conv_keys)
            for offset, key in enumerate(keys):
                options = list(getattr(getattr(self.space, kind), key))
                x[slot, first + offset] = options.index(getattr(layer, key)) / max(
                    len(options) - 1, 1
                )
        return x

    def loss(self, spec: ArchSpec) -> float:
        x = self.embed(spec)
        slot_terms = [f(row) for f, row in zip(self.per_slot, x, strict=True)]
        additive = sum(slot_terms) / math.sqrt(self.slots)
        z = (additive + self.joint(x.ravel())) / math.sqrt(2.0)
        return BASE_LOSS * math.exp(LOG_SPREAD * z)

    def _r1(self, spec: ArchSpec) -> R1Result:
        key = spec.digest()
        hit = key in self.seen
        self.seen.add(key)
        # No training: no overfitting, no epochs.
        return R1Result(-self.loss(spec), key, hit)

    def budget_key(self, spec: ArchSpec) -> str | None:
        return None if penalty(spec, self.cfg) is not None else spec.digest()

    def prefetch(self, specs: Sequence[ArchSpec]) -> None:
        """Nothing to get ready: the surrogate answers at once."""

    def __call__(self, spec: ArchSpec) -> Evaluation:
        return score(spec, self.cfg, self._r1)
