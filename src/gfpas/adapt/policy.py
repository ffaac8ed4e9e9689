"""A policy network as a flat weight vector, evaluated for many weight vectors in one call.

The rollouts of a population step in lockstep: at each step the P perturbed policies see P
frames and one `torch.func.vmap` over `functional_call` computes all P actions. A batched and a
single forward pass differ in the last float32 bits (≤ 3e-8 on an action here); the rewards
they earn, sums of 0/1/2 per step, came out equal in every test and bench run, but an event on
a threshold could in principle flip.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch.func import functional_call, vmap

from gfpas.adapt.config import Perturbation
from gfpas.models.cloning import BehaviouralCloning

_LOW = np.array([-1.0, 0.0, 0.0])
_HIGH = np.array([1.0, 1.0, 1.0])


class PolicyFamily:
    """All policies with one architecture and input normalisation, told apart by weights."""

    def __init__(self, model: BehaviouralCloning) -> None:
        self.model = model.eval()
        self.model.requires_grad_(False)
        named = list(self.model.named_parameters())
        self._names = [name for name, _ in named]
        self._shapes = [tuple(p.shape) for _, p in named]
        self._sizes = [p.numel() for _, p in named]

    @property
    def dim(self) -> int:
        return sum(self._sizes)

    def flat(self) -> np.ndarray:
        """The model's own weights as a float32 vector (the optimizer's iterate)."""
        return torch.cat([p.detach().flatten() for p in self.model.parameters()]).numpy()

    def layer_scales(self, floor: float = 1e-3) -> np.ndarray:
        """Per-weight scale: the RMS of the weight tensor of the layer each weight belongs to
        (a bias shares its layer's), floored so a layer of zeros still gets perturbed."""
        named = dict(self.model.named_parameters())
        pieces = []
        for name, size in zip(self._names, self._sizes, strict=True):
            prefix, _, kind = name.rpartition(".")
            source = named.get(f"{prefix}.weight", named[name]) if kind == "bias" else named[name]
            rms = float(source.detach().double().square().mean().sqrt())
            pieces.append(np.full(size, max(rms, floor), dtype=np.float32))
        return np.concatenate(pieces)

    def load(self, weights: np.ndarray) -> BehaviouralCloning:
        """The model with `weights` in place."""
        torch.nn.utils.vector_to_parameters(
            torch.from_numpy(np.asarray(weights, dtype=np.float32)), self.model.parameters()
        )
        return self.model

    def _unflatten(self, weights: torch.Tensor) -> dict[str, torch.Tensor]:
        chunks = torch.split(weights, self._sizes, dim=-1)
        return {
            name: chunk.reshape(weights.shape[0], *shape)
            for name, shape, chunk in zip(self._names, self._shapes, chunks, strict=True)
        }

    def _forward(self, params: dict[str, torch.Tensor], frame: torch.Tensor) -> torch.Tensor:
        return functional_call(self.model, params, (frame[None],))[0]

    def act(self, weights: np.ndarray, frames: np.ndarray) -> np.ndarray:
        """weights (P, dim) and uint8 frames (P, H, W, 3) → actions (P, 3) within the action
        space (steering, throttle, brake)."""
        if weights.shape[0] != frames.shape[0]:
            raise ValueError(f"{weights.shape[0]} weight vectors for {frames.shape[0]} frames")
        with torch.no_grad():
            out = vmap(self._forward)(
                self._unflatten(torch.from_numpy(np.asarray(weights, dtype=np.float32))),
                torch.from_numpy(np.ascontiguousarray(frames)),
            )
        return np.clip(out.numpy(), _LOW, _HIGH)


@dataclass(frozen=True)
class Parameterisation:
    """The optimizer's iterate z (starting at 0) ↔ the policy's weights θ0 + scale ⊙ z."""

    origin: np.ndarray
    scale: np.ndarray

    @classmethod
    def of(cls, family: PolicyFamily, perturbation: Perturbation) -> Parameterisation:
        origin = family.flat()
        if perturbation is Perturbation.absolute:
            return cls(origin, np.ones_like(origin))
        return cls(origin, family.layer_scales())

    def weights(self, z: np.ndarray) -> np.ndarray:
        """Weights of one iterate (dim,) or of a population (P, dim)."""
        return (self.origin + self.scale * z).astype(np.float32, copy=False)
