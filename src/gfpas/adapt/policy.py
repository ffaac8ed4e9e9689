"""A policy network as a flat weight vector, evaluated for many weight vectors in one call.

The rollouts of a population step in lockstep: at each step the P perturbed policies see P
frames and one `torch.func.vmap` over `functional_call` computes all P actions. A batched and a
single forward pass differ in the last float32 bits (≤ 3e-8 on an action here); the rewards
they earn, sums of 0/1/2 per step, came out equal in every test and bench run, but an event on
a threshold could in principle flip.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
import torch
from torch.func import functional_call, vmap

from gfpas.adapt.config import Perturbation
from gfpas.models.cloning import BehaviouralCloning

_LOW = np.array([-1.0, 0.0, 0.0])
_HIGH = np.array([1.0, 1.0, 1.0])


class PolicyFamily:
    """All policies with one architecture and input normalisation, told apart by weights.

    `model` stays on the CPU (loading weights, the test split, saving); the batched forward
    passes of `act` run on `device` ("cpu" or "cuda", from the `device` config key), on a copy
    of the model made there on first use, in each process that acts (a worker builds its own:
    the copy is not pickled with the family).
    """

    def __init__(self, model: BehaviouralCloning, device: str = "cpu") -> None:
        self.model = model.eval()
        self.model.requires_grad_(False)
        self.device = device
        self._acting: BehaviouralCloning | None = None
        named = list(self.model.named_parameters())
        self._names = [name for name, _ in named]
        self._shapes = [tuple(p.shape) for _, p in named]
        self._sizes = [p.numel() for _, p in named]

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_acting": None}

    @property
    def acting_model(self) -> BehaviouralCloning:
        """The module `act` calls, on `device`: the model itself on the CPU."""
        if self._acting is None:
            self._acting = (
                self.model if self.device == "cpu" else copy.deepcopy(self.model).to(self.device)
            )
        return self._acting

    def on_device(self, weights: np.ndarray | torch.Tensor) -> torch.Tensor:
        """(P, dim) weights as float32 on `device`: made once per population, so that the
        steps of its episodes do not copy them again."""
        if isinstance(weights, torch.Tensor):
            return weights.to(self.device, torch.float32)
        return torch.from_numpy(np.asarray(weights, dtype=np.float32)).to(self.device)

    @property
    def dim(self) -> int:
        return sum(self._sizes)

    def flat(self) -> np.ndarray:
        """The model's own weights as a float32 vector (the optimizer's iterate)."""
        return torch.cat([p.detach().flatten() for p in self.model.parameters()]).numpy()

    def layers(self) -> list[str]:
        """The policy's layers, input to output: the modules that hold parameters."""
        return list(dict.fromkeys(name.rpartition(".")[0] for name in self._names))

    def in_last_layers(self, count: int) -> np.ndarray:
        """Per weight: whether it belongs to one of the last `count` layers."""
        layers = self.layers()
        if count > len(layers):
            raise ValueError(
                f"task.last_layers={count} is not allowed: the policy has {len(layers)} layers"
            )
        last = set(layers[-count:])
        return np.concatenate(
            [
                np.full(size, name.rpartition(".")[0] in last)
                for name, size in zip(self._names, self._sizes, strict=True)
            ]
        )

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
        """The model with `weights` copied into its parameters.

        Copied, not made views of `weights` (as torch's vector_to_parameters does): a view
        sits at another memory alignment, the convolutions then sum in another order, and the
        network acts differently in the last bits from the checkpoint it came from. Driven
        closed loop, that was enough to crash in other episodes (bojarski's BC: 70.0 % against
        70.9 % reward over the same 50 target episodes)."""
        flat = torch.from_numpy(np.asarray(weights, dtype=np.float32))
        with torch.no_grad():
            for parameter, chunk in zip(
                self.model.parameters(), torch.split(flat, self._sizes), strict=True
            ):
                parameter.copy_(chunk.view_as(parameter))
        return self.model

    def _unflatten(self, weights: torch.Tensor) -> dict[str, torch.Tensor]:
        chunks = torch.split(weights, self._sizes, dim=-1)
        return {
            name: chunk.reshape(weights.shape[0], *shape)
            for name, shape, chunk in zip(self._names, self._shapes, chunks, strict=True)
        }

    def _forward(self, params: dict[str, torch.Tensor], frame: torch.Tensor) -> torch.Tensor:
        return functional_call(self.acting_model, params, (frame[None],))[0]

    def act(self, weights: np.ndarray | torch.Tensor, frames: np.ndarray) -> np.ndarray:
        """weights (P, dim), as an array or as `on_device` made them, and uint8 frames
        (P, H, W, 3) → actions (P, 3) within the action space (steering, throttle, brake)."""
        if weights.shape[0] != frames.shape[0]:
            raise ValueError(f"{weights.shape[0]} weight vectors for {frames.shape[0]} frames")
        with torch.no_grad():
            out = vmap(self._forward)(
                self._unflatten(self.on_device(weights)),
                torch.from_numpy(np.ascontiguousarray(frames)).to(self.device),
            )
        return np.clip(out.cpu().numpy(), _LOW, _HIGH)


@dataclass(frozen=True)
class Parameterisation:
    """The optimizer's iterate z (starting at 0) ↔ the policy's weights θ0 + scale ⊙ z."""

    origin: np.ndarray
    scale: np.ndarray

    @classmethod
    def of(
        cls, family: PolicyFamily, perturbation: Perturbation, last_layers: int | None = None
    ) -> Parameterisation:
        """`last_layers` N: a zero scale on every weight outside the last N layers, so they
        keep their starting values. The optimizer still draws noise for them, but the
        rewards do not depend on it, so its estimate for the adapted weights is that of an
        optimizer over those weights alone."""
        origin = family.flat()
        if perturbation is Perturbation.absolute:
            scale = np.ones_like(origin)
        else:
            scale = family.layer_scales()
        if last_layers is not None:
            scale = np.where(family.in_last_layers(last_layers), scale, 0).astype(np.float32)
        return cls(origin, scale)

    def weights(self, z: np.ndarray) -> np.ndarray:
        """Weights of one iterate (dim,) or of a population (P, dim)."""
        return (self.origin + self.scale * z).astype(np.float32, copy=False)
