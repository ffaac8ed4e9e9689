"""The choices that describe a network, one layer at a time, and which of them are allowed.

A layer is described by its type (conv or fc) and then by that type's hyper-parameters, each a
pick from the search space's list. Conv layers come before fc layers and neither may exceed the
space's maximum count (fc is offered only while the fc layers left can hold the rest of the
depth), so every decoded ArchSpec lies in the space and has the asked depth. With a `Fit`
(gfpas.search.fit), options after which the child cannot be trained (its feature map collapses,
or it cannot stay within the parameter budget) are not offered either; without one, whether
the map collapses is left to the builder, and such a child gets a recorded penalty.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import fields

import numpy as np

from gfpas.models.arch import ArchSpec, ConvLayer, FcLayer
from gfpas.models.space import SearchSpace
from gfpas.search.fit import Fit

LAYER_TYPES = ("conv", "fc")
CONV_KEYS = tuple(f.name for f in fields(ConvLayer))
FC_KEYS = tuple(f.name for f in fields(FcLayer))

# choose(head, allowed) → index of the chosen option of `head`; `allowed` masks the options.
Chooser = Callable[[str, np.ndarray], int]
# The choices a decoding made, one dict per layer: head → index of the option chosen.
Decisions = list[dict[str, int]]


def heads(space: SearchSpace) -> dict[str, int]:
    """Every decision head and its number of options, in a fixed order."""
    sizes = {"type": len(LAYER_TYPES)}
    sizes.update({f"conv.{k}": len(getattr(space.conv, k)) for k in CONV_KEYS})
    sizes.update({f"fc.{k}": len(getattr(space.fc, k)) for k in FC_KEYS})
    return sizes


def max_depth(space: SearchSpace) -> int:
    return space.max_conv_layers + space.max_fc_layers


def decode(space: SearchSpace, depth: int, choose: Chooser, fit: Fit | None = None) -> ArchSpec:
    """An ArchSpec of `depth` layers (capped at the space's maximum), built by `choose`; with
    `fit`, only options after which the child can still be trained are offered."""
    spec = ArchSpec()
    depth = min(depth, max_depth(space))
    for placed in range(depth):
        # fc only while the fc layers left can still hold every layer still to place.
        fc_room = space.max_fc_layers - len(spec.fc)
        allowed = np.array(
            [not spec.fc and len(spec.conv) < space.max_conv_layers, depth - placed <= fc_room]
        )
        here = None if fit is None else fit.at(spec, depth)
        if here is not None:
            allowed = here.types(allowed, LAYER_TYPES)
        kind = LAYER_TYPES[choose("type", allowed)]
        choices = space.conv if kind == "conv" else space.fc
        values = {}
        for key in CONV_KEYS if kind == "conv" else FC_KEYS:
            options = list(getattr(choices, key))
            if here is None:
                offered = np.ones(len(options), dtype=bool)
            else:
                offered = here.options(kind, values, key, options)
            values[key] = options[choose(f"{kind}.{key}", offered)]
        if kind == "conv":
            spec.conv.append(ConvLayer(**values))
        else:
            spec.fc.append(FcLayer(**values))
    return spec


def uniform_chooser(rng: np.random.Generator) -> Chooser:
    """Every allowed option equally likely: the random-search baseline."""

    def choose(head: str, allowed: np.ndarray) -> int:
        return int(rng.choice(np.flatnonzero(allowed)))

    return choose


def recording(choose: Chooser) -> tuple[Chooser, Decisions]:
    """`choose`, and the list it fills with the decisions it makes (a layer starts at "type")."""
    decisions: Decisions = []

    def record(head: str, allowed: np.ndarray) -> int:
        if head == "type":
            decisions.append({})
        index = choose(head, allowed)
        decisions[-1][head] = index
        return index

    return record, decisions


def replaying(decisions: Decisions, rng: np.random.Generator) -> Chooser:
    """Makes `decisions` again where the grammar still allows them; a decision they lack (a
    layer past their end, a head of the other layer type) or that is no longer allowed is drawn
    uniformly. So an edited copy of a child's decisions decodes to a valid child."""
    layer = -1

    def choose(head: str, allowed: np.ndarray) -> int:
        nonlocal layer
        layer += head == "type"
        index = decisions[layer].get(head) if layer < len(decisions) else None
        if index is None or not allowed[index]:
            index = int(rng.choice(np.flatnonzero(allowed)))
        return index

    return choose


def changed_decisions(a: Decisions, b: Decisions) -> int:
    """How many (layer, head) decisions differ between two decodings; a decision one of them
    makes and the other does not (a layer of the other type, or past the other's depth)
    counts as one."""
    count = 0
    for layer in range(max(len(a), len(b))):
        first = a[layer] if layer < len(a) else {}
        second = b[layer] if layer < len(b) else {}
        count += sum(first.get(h) != second.get(h) for h in first.keys() | second.keys())
    return count
