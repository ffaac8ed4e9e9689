"""Which options of a decoding can still lead to a child that is trained: one whose feature map
does not collapse on the input and whose parameter count can stay within the budget.

The decoder (:func:`gfpas.search.grammar.decode`) asks, at each decision, which options leave
a completion of the asked depth that trains. The answer is optimistic, never wrong the other
way: an option is dropped only if no completion can fit. Each term of the parameter count of
the best completion is bounded on its own (the remaining conv layers cost their smallest
filters, yet shrink the map as far as any choices can), so a child decoded this way can still
end over the budget where the bound was loose. When no option is left within it, the options
whose map does not collapse are offered (17 of 2,000 uniform draws of Table 1's children at
depths 1-12, under PilotNet's budget, ended over it so, and none collapsed); when every option
collapses, all are. The reward's penalty then applies as before.

Without this, 80-92 % of uniform draws of Table 1's children at depth 3-5 are penalised under
PilotNet's budget (docs/search.md), and a search at those depths spends its iterations among
them.
"""

from __future__ import annotations

import math

import numpy as np

from gfpas.models.arch import ArchSpec
from gfpas.models.builder import INPUT_SHAPE, ArchitectureError, layer_table
from gfpas.models.space import SearchSpace

INFEASIBLE = math.inf


class Fit:
    """The trainability test of `space`'s children on `input_shape` frames, `param_budget`
    parameters at most (None: only the map must not collapse), `outputs` head units."""

    def __init__(
        self,
        space: SearchSpace,
        param_budget: int | None,
        outputs: int = 3,
        input_shape: tuple[int, int, int] = INPUT_SHAPE,
    ) -> None:
        self.space = space
        self.budget = INFEASIBLE if param_budget is None else param_budget
        self.outputs = outputs
        self.input_shape = input_shape
        conv = space.conv
        self.min_filters = min(conv.filters)
        self.min_height, self.min_width = min(conv.filter_height), min(conv.filter_width)
        self.min_kernel = self.min_height * self.min_width
        self.min_units = min(space.fc.units)
        # Per dimension (height, width): the filter sizes and strides, and the pools.
        self._dims = (
            (tuple(conv.filter_height), tuple(conv.stride_height)),
            (tuple(conv.filter_width), tuple(conv.stride_width)),
        )
        self._pools = tuple(conv.max_pool)
        # (dim, n, size, stride, pool, more) → _smallest's answer; a plain dict, so a Fit
        # pickles with its controller.
        self._memo: dict[tuple, float] = {}

    # -- the map -----------------------------------------------------------------------------

    def _outputs(self, n: int, sizes: tuple[int, ...], strides: tuple[int, ...], pools) -> set:
        """The sizes one conv layer can leave of an `n`-wide dimension without collapsing."""
        out = set()
        for size in sizes:
            if size > n:
                continue
            for stride in strides:
                conv = (n - size) // stride + 1
                out.update(conv // pool for pool in pools if pool <= conv)
        return out

    def _smallest(
        self, dim: int, n: int, size: int | None, stride: int | None, pool: int | None, more: int
    ) -> float:
        """The smallest a dimension of size `n` can be after one conv layer whose filter size,
        stride and pool are those given (None: any of the space's) and `more` layers of any
        choices, none collapsing; INFEASIBLE if there is no such path."""
        key = (dim, n, size, stride, pool, more)
        if key not in self._memo:
            self._memo[key] = self._smallest_path(*key)
        return self._memo[key]

    def _smallest_path(
        self, dim: int, n: int, size: int | None, stride: int | None, pool: int | None, more: int
    ) -> float:
        sizes, strides = self._dims[dim]
        first = self._outputs(
            n,
            sizes if size is None else (size,),
            strides if stride is None else (stride,),
            self._pools if pool is None else (pool,),
        )
        if more == 0:
            return min(first, default=INFEASIBLE)
        return min(
            (self._smallest(dim, o, None, None, None, more - 1) for o in first),
            default=INFEASIBLE,
        )

    # -- the parameter count -----------------------------------------------------------------

    def _fc_rest(self, features: float, layers: int) -> float:
        """The fewest parameters of `layers` fc layers and the head on `features` inputs."""
        if layers == 0:
            return features * self.outputs + self.outputs
        units = self.min_units
        return (
            features * units
            + units
            + (layers - 1) * (units * units + units)
            + units * self.outputs
            + self.outputs
        )

    def conv_bound(
        self,
        channels: int,
        height: int,
        width: int,
        chosen: dict,
        rest: int,
        conv_room: int,
        fc_room: int,
    ) -> float:
        """A lower bound on the parameters from a conv layer with the `chosen` hyper-parameters
        (the others free) on a `channels`×`height`×`width` map to the head, with `rest` layers
        after it, at most `conv_room` of them conv and `fc_room` fc; INFEASIBLE if every such
        completion collapses."""
        kernel = chosen.get("filter_height", self.min_height) * chosen.get(
            "filter_width", self.min_width
        )
        filters = chosen.get("filters", self.min_filters)
        own = kernel * channels * filters + filters
        pool = chosen.get("max_pool")
        best = INFEASIBLE
        for more in range(max(0, rest - fc_room), min(rest, conv_room) + 1):
            h = self._smallest(
                0, height, chosen.get("filter_height"), chosen.get("stride_height"), pool, more
            )
            w = self._smallest(
                1, width, chosen.get("filter_width"), chosen.get("stride_width"), pool, more
            )
            if h == INFEASIBLE or w == INFEASIBLE:
                continue
            if more == 0:
                after, features = 0, filters * h * w
            else:
                # The layers after: the fewest filters, the smallest kernel.
                smallest = self.min_kernel * self.min_filters
                after = (smallest * filters + self.min_filters) + (more - 1) * (
                    smallest * self.min_filters + self.min_filters
                )
                features = self.min_filters * h * w
            best = min(best, own + after + self._fc_rest(features, rest - more))
        return best

    def fc_bound(self, features: int, chosen: dict, rest: int) -> float:
        """A lower bound on the parameters from an fc layer with the `chosen` hyper-parameters
        on `features` inputs to the head, with `rest` fc layers after it."""
        units = chosen.get("units", self.min_units)
        return features * units + units + self._fc_rest(units, rest)

    def at(self, spec: ArchSpec, depth: int) -> Layer:
        """The questions about the next layer of a `depth`-layer child that continues
        `spec`."""
        return Layer(self, spec, depth)


class Layer:
    """The next layer's place: what the layers before it leave (map or features, parameters),
    and how many layers, conv and fc, may follow it."""

    def __init__(self, fit: Fit, spec: ArchSpec, depth: int) -> None:
        self.fit = fit
        self.rest = depth - len(spec.conv) - len(spec.fc) - 1
        self.conv_room = fit.space.max_conv_layers - len(spec.conv) - 1
        self.fc_room = fit.space.max_fc_layers - len(spec.fc)
        try:
            self.shape, self.params = placed(spec, fit.input_shape)
        except ArchitectureError:
            # A layer placed where nothing fitted collapsed the map: nothing can train.
            self.shape, self.params = None, INFEASIBLE

    def bound(self, kind: str, chosen: dict) -> float:
        """A lower bound on the parameters of the child if this layer is a `kind` layer of
        the `chosen` hyper-parameters."""
        if self.shape is None:
            return INFEASIBLE
        if kind == "fc":
            return self.params + self.fit.fc_bound(math.prod(self.shape), chosen, self.rest)
        channels, height, width = self.shape
        return self.params + self.fit.conv_bound(
            channels, height, width, chosen, self.rest, self.conv_room, self.fc_room
        )

    def _offered(self, bounds: list[float], allowed: np.ndarray) -> np.ndarray:
        """The allowed options whose bound fits the budget. Where none does (a bound was
        loose at an earlier decision, or no child of this depth fits the budget), those whose
        map does not collapse: the child will be over the budget and get its graded penalty.
        Where every one collapses, all allowed ones."""
        bounds_arr = np.array(bounds)
        for test in (
            (bounds_arr != INFEASIBLE) & (bounds_arr <= self.fit.budget),
            bounds_arr != INFEASIBLE,
        ):
            offered = allowed & test
            if offered.any():
                return offered
        return allowed

    def types(self, allowed: np.ndarray, kinds: tuple[str, ...]) -> np.ndarray:
        """`allowed` (over the layer types `kinds`) less the types after which no child
        trains."""
        bounds = [
            self.bound(kind, {}) if ok else INFEASIBLE
            for ok, kind in zip(allowed, kinds, strict=True)
        ]
        return self._offered(bounds, allowed)

    def options(self, kind: str, chosen: dict, key: str, options: list) -> np.ndarray:
        """Which of `options` for the layer's `key` (its other `chosen` hyper-parameters
        made) leave a child that can train."""
        bounds = [self.bound(kind, {**chosen, key: option}) for option in options]
        return self._offered(bounds, np.ones(len(options), dtype=bool))


def placed(spec: ArchSpec, input_shape: tuple[int, int, int]) -> tuple[tuple[int, ...], int]:
    """The output shape of the layers of `spec` placed so far (channels, height, width for
    conv layers; (units,) once flattened) and their parameters (the head's not counted)."""
    rows = layer_table(spec, input_shape)
    body = rows[:-1]  # the head is the last row
    shape = body[-1].output_shape if spec.fc else _map_shape(body, input_shape)
    return shape, sum(row.parameters for row in body)


def _map_shape(rows: list, input_shape: tuple[int, int, int]) -> tuple[int, ...]:
    # The row before "flatten": the last conv layer's output (or the input, with none).
    before = [row for row in rows if row.name != "flatten"]
    return before[-1].output_shape if before else input_shape
