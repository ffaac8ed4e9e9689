"""The RNN controller (paper Sec. 3.2): a 3-layer LSTM with 10 units and a softmax head per
hyper-parameter, whose flat weight vector is what the gradient-free engine optimises.

Each decision feeds the LSTM the embedding of the previous choice (a learned start vector for
the first), and the head of the current hyper-parameter turns the top layer's output into
logits. The heads are shared by all layers, so a deeper network needs no new weights and the
search keeps its optimizer state when it grows the child.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from gfpas.models.arch import ArchSpec
from gfpas.models.space import SearchSpace
from gfpas.search import grammar
from gfpas.search.config import ControllerConfig, Decoding


class Controller(nn.Module):
    def __init__(self, space: SearchSpace, cfg: ControllerConfig) -> None:
        super().__init__()
        self.space = space
        self.cfg = cfg
        self.sizes = grammar.heads(space)
        self.start = nn.Parameter(torch.zeros(cfg.hidden))
        self.lstm = nn.LSTM(cfg.hidden, cfg.hidden, num_layers=cfg.layers)
        self.logits = nn.ModuleDict(
            {self._key(h): nn.Linear(cfg.hidden, n) for h, n in self.sizes.items()}
        )
        self.embed = nn.ModuleDict(
            {self._key(h): nn.Embedding(n, cfg.hidden) for h, n in self.sizes.items()}
        )
        self.requires_grad_(False)

    @staticmethod
    def _key(head: str) -> str:
        # ModuleDict keys may not contain dots nor shadow Module attributes ("type").
        return "head_" + head.replace(".", "__")

    @property
    def dim(self) -> int:
        return sum(p.numel() for p in self.parameters())

    def initial_weights(self, seed: int) -> np.ndarray:
        rng = np.random.default_rng(seed)
        return rng.laplace(0.0, self.cfg.init_scale, self.dim).astype(np.float32)

    def load_flat(self, theta: np.ndarray) -> None:
        if theta.size != self.dim:
            raise ValueError(f"controller has {self.dim} weights, got a vector of {theta.size}")
        nn.utils.vector_to_parameters(
            torch.from_numpy(np.asarray(theta, np.float32)), self.parameters()
        )

    def decode(self, theta: np.ndarray, depth: int, seed: int = 0) -> ArchSpec:
        """The child that weights `theta` describe: argmax of each softmax (greedy) or a draw
        from it (sample, seeded by `seed`); masked options are never picked."""
        self.load_flat(theta)
        generator = torch.Generator().manual_seed(seed)
        state: tuple[torch.Tensor, torch.Tensor] | None = None
        previous = self.start

        def choose(head: str, allowed: np.ndarray) -> int:
            nonlocal state, previous
            output, state = self.lstm(previous.view(1, 1, -1), state)
            logits = self.logits[self._key(head)](output.view(-1))
            logits = logits.masked_fill(~torch.from_numpy(allowed), float("-inf"))
            if self.cfg.decoding is Decoding.greedy:
                index = int(torch.argmax(logits))
            else:
                index = int(torch.multinomial(torch.softmax(logits, 0), 1, generator=generator))
            previous = self.embed[self._key(head)].weight[index]
            return index

        with torch.no_grad():
            return grammar.decode(self.space, depth, choose)
