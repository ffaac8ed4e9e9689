"""The RNN controller (paper Sec. 3.2): a 3-layer LSTM with 10 units and a softmax head per
hyper-parameter, whose flat weight vector is what the gradient-free engine optimises.

Each decision feeds the LSTM the embedding of the previous choice (a learned start vector for
the first) and a one-hot of the index of the layer being described, and the head of the
current hyper-parameter turns the top level's output into logits. The heads are shared by all
layers, so growing the child needs no new weights and the search keeps its optimizer state;
the one-hot lets the same heads choose different layers at different depths.
"""

from __future__ import annotations

import math

import numpy as np

from gfpas.models.arch import ArchSpec
from gfpas.models.space import SearchSpace
from gfpas.search import grammar
from gfpas.search.config import ControllerConfig, Decoding
from gfpas.search.fit import Fit


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))


def _standardise(h: np.ndarray) -> np.ndarray:
    """`h` shifted and scaled to zero mean and unit variance over its units (no weights)."""
    # sum and dot, not mean and std: numpy's reductions cost most of a decoding step.
    centred = h - h.sum() / h.size
    return centred / (math.sqrt(float(centred @ centred) / h.size) + 1e-6)


def lstm_step(
    weight: np.ndarray, bias: np.ndarray, x: np.ndarray, h: np.ndarray, c: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """One step of an LSTM level: (h', c') from input `x` and state (h, c). `weight` is
    [W_ih | W_hh] and `bias` b_ih + b_hh, their rows in the gate order i, f, o, g."""
    gates = weight @ np.concatenate([x, h]) + bias
    n = h.size
    sigmoids = _sigmoid(gates[: 3 * n])
    c = sigmoids[n : 2 * n] * c + sigmoids[:n] * np.tanh(gates[3 * n :])
    return sigmoids[2 * n :] * np.tanh(c), c


class Controller:
    """The weights are one flat float32 vector, laid out as torch's nn.LSTM and nn.Linear lay
    out theirs (per level: W_ih, W_hh, b_ih, b_hh; gates in the order i, f, g, o). Decoding
    runs in numpy: an iteration decodes 2K + 1 children of ~10-unit steps, where torch's
    per-call overhead dominated (a 4-layer child: ≈1 ms in numpy, ≈100 ms with nn.LSTM on
    this 2-core machine), and the surrogate benchmark decodes hundreds of thousands.

    The stacked LSTM's levels standardise their output before the next level (and the heads)
    read it. With Laplace(0, 0.07) weights a level passes on about a tenth of its input's
    variation next to its own biases, so without this the top output is nearly the same at
    every step, the heads' biases decide, and greedy decoding repeats one layer at every depth.
    """

    def __init__(self, space: SearchSpace, cfg: ControllerConfig, fit: Fit | None = None) -> None:
        self.space = space
        self.cfg = cfg
        # With a Fit, only options after which the child can be trained are decoded.
        self.fit = fit
        self.sizes = grammar.heads(space)
        self.positions = grammar.max_depth(space)
        h = cfg.hidden
        shapes: dict[str, tuple[int, ...]] = {"start": (h,)}
        for level in range(cfg.layers):
            inputs = h + self.positions if level == 0 else h
            shapes |= {
                f"lstm{level}.w_ih": (4 * h, inputs),
                f"lstm{level}.w_hh": (4 * h, h),
                f"lstm{level}.b_ih": (4 * h,),
                f"lstm{level}.b_hh": (4 * h,),
            }
        for head, n in self.sizes.items():
            shapes |= {f"{head}.weight": (n, h), f"{head}.bias": (n,), f"{head}.embed": (n, h)}
        self._shapes = shapes
        self.dim = sum(int(np.prod(shape)) for shape in shapes.values())

    def initial_weights(self, seed: int) -> np.ndarray:
        return self.draw_weights(np.random.default_rng(seed))

    def draw_weights(self, rng: np.random.Generator) -> np.ndarray:
        """Weights drawn from the paper's initialisation, Laplace(0, init_scale)."""
        return rng.laplace(0.0, self.cfg.init_scale, self.dim).astype(np.float32)

    def _unflatten(self, theta: np.ndarray) -> dict[str, np.ndarray]:
        theta = np.asarray(theta, np.float32).ravel()
        if theta.size != self.dim:
            raise ValueError(f"controller has {self.dim} weights, got a vector of {theta.size}")
        weights, offset = {}, 0
        for name, shape in self._shapes.items():
            size = int(np.prod(shape))
            weights[name] = theta[offset : offset + size].reshape(shape)
            offset += size
        return weights

    def decode(self, theta: np.ndarray, depth: int, seed: int = 0) -> ArchSpec:
        """The child that weights `theta` describe: argmax of each softmax (greedy) or a draw
        from it (sample, seeded by `seed`); masked options are never picked."""
        return self.decode_decisions(theta, depth, seed)[0]

    def decode_decisions(
        self, theta: np.ndarray, depth: int, seed: int = 0
    ) -> tuple[ArchSpec, grammar.Decisions]:
        """:meth:`decode`, and the decisions that made the child."""
        w = self._unflatten(theta)
        rng = np.random.default_rng(seed)
        h = self.cfg.hidden
        # Per level, [W_ih | W_hh] and b_ih + b_hh, their rows reordered from torch's gate
        # order i, f, g, o to i, f, o, g: one product and one sigmoid a step.
        order = np.r_[0 : 2 * h, 3 * h : 4 * h, 2 * h : 3 * h]
        levels = [
            (
                np.concatenate([w[f"lstm{level}.w_ih"], w[f"lstm{level}.w_hh"]], axis=1)[order],
                (w[f"lstm{level}.b_ih"] + w[f"lstm{level}.b_hh"])[order],
            )
            for level in range(self.cfg.layers)
        ]
        hidden = [np.zeros(h, np.float32) for _ in levels]
        cells = [np.zeros(h, np.float32) for _ in levels]
        previous = w["start"]
        position = np.zeros(self.positions, np.float32)
        layer = -1

        def choose(head: str, allowed: np.ndarray) -> int:
            nonlocal previous, layer
            if head == "type":
                layer += 1
                position[:] = 0.0
                position[layer] = 1.0
            x = np.concatenate([previous, position])
            for level, (weight, bias) in enumerate(levels):
                hidden[level], cells[level] = lstm_step(
                    weight, bias, x, hidden[level], cells[level]
                )
                x = _standardise(hidden[level])
            logits = np.where(allowed, w[f"{head}.weight"] @ x + w[f"{head}.bias"], -np.inf)
            if self.cfg.decoding is Decoding.greedy:
                index = int(np.argmax(logits))
            else:
                p = np.exp(logits - logits.max())
                index = int(rng.choice(logits.size, p=p / p.sum()))
            previous = w[f"{head}.embed"][index]
            return index

        record, decisions = grammar.recording(choose)
        return grammar.decode(self.space, depth, record, self.fit), decisions
