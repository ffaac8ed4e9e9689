"""ArchSpec + input shape → torch module, with exact parameter counts and collapse checks.

Convolutions are 'valid' (no padding), as PilotNet's: 66x200 → 31x98 → 14x47 → 5x22 → 3x20 →
1x18. Each conv layer is conv → ReLU → max-pool (if > 1) → dropout (if keep < 1); each fc layer
is linear → ReLU → dropout; the head is linear. A layer whose input is smaller than its filter
or pool is rejected before anything is built, with the layer and the shapes in the message.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from gfpas.models.arch import ArchSpec

if TYPE_CHECKING:
    from torch import nn

INPUT_SHAPE = (3, 66, 200)  # channels, height, width: the paper's frames


class ArchitectureError(ValueError):
    """An architecture that cannot be built on its input (its feature map collapses)."""


@dataclass(frozen=True)
class LayerRow:
    name: str
    output_shape: tuple[int, ...]
    parameters: int


def layer_table(spec: ArchSpec, input_shape: tuple[int, int, int] = INPUT_SHAPE) -> list[LayerRow]:
    channels, height, width = input_shape
    rows = []
    for index, layer in enumerate(spec.conv):
        kernel = f"{layer.filter_height}x{layer.filter_width}"
        label = f"conv[{index}] {kernel}/{layer.stride_height}x{layer.stride_width}"
        if height < layer.filter_height or width < layer.filter_width:
            raise ArchitectureError(
                f"{label}: its {height}x{width} input is smaller than its "
                f"{layer.filter_height}x{layer.filter_width} filter (the feature map collapses)"
            )
        height = (height - layer.filter_height) // layer.stride_height + 1
        width = (width - layer.filter_width) // layer.stride_width + 1
        parameters = (
            layer.filter_height * layer.filter_width * channels * layer.filters + layer.filters
        )
        channels = layer.filters
        rows.append(LayerRow(f"{label} x{layer.filters}", (channels, height, width), parameters))
        if layer.max_pool > 1:
            if height < layer.max_pool or width < layer.max_pool:
                raise ArchitectureError(
                    f"conv[{index}] max-pool {layer.max_pool}: its {height}x{width} input is "
                    f"smaller than the pool (the feature map collapses)"
                )
            height, width = height // layer.max_pool, width // layer.max_pool
            rows.append(LayerRow(f"  max-pool {layer.max_pool}", (channels, height, width), 0))
        if layer.dropout_keep < 1:
            rows.append(
                LayerRow(f"  dropout keep {layer.dropout_keep:g}", (channels, height, width), 0)
            )
    features = channels * height * width
    rows.append(LayerRow("flatten", (features,), 0))
    for index, layer in enumerate(spec.fc):
        rows.append(
            LayerRow(
                f"fc[{index}] {layer.units}", (layer.units,), features * layer.units + layer.units
            )
        )
        features = layer.units
        if layer.dropout_keep < 1:
            rows.append(LayerRow(f"  dropout keep {layer.dropout_keep:g}", (features,), 0))
    rows.append(
        LayerRow(f"head {spec.outputs}", (spec.outputs,), features * spec.outputs + spec.outputs)
    )
    return rows


def parameter_count(spec: ArchSpec, input_shape: tuple[int, int, int] = INPUT_SHAPE) -> int:
    return sum(row.parameters for row in layer_table(spec, input_shape))


def build(spec: ArchSpec, input_shape: tuple[int, int, int] = INPUT_SHAPE) -> nn.Sequential:
    # torch only here: the layer table and parameter count (config validation, task=describe)
    # are plain arithmetic and must not pay torch's import.
    from torch import nn

    rows = layer_table(spec, input_shape)  # collapse → ArchitectureError before building
    features = next(r.output_shape[0] for r in rows if r.name == "flatten")
    modules: list[nn.Module] = []
    channels = input_shape[0]
    for layer in spec.conv:
        modules += [
            nn.Conv2d(channels, layer.filters, (layer.filter_height, layer.filter_width),
                      stride=(layer.stride_height, layer.stride_width)),
            nn.ReLU(),
        ]  # fmt: skip
        if layer.max_pool > 1:
            modules.append(nn.MaxPool2d(layer.max_pool))
        if layer.dropout_keep < 1:
            modules.append(nn.Dropout(p=1.0 - layer.dropout_keep))
        channels = layer.filters
    modules.append(nn.Flatten())
    for layer in spec.fc:
        modules += [nn.Linear(features, layer.units), nn.ReLU()]
        if layer.dropout_keep < 1:
            modules.append(nn.Dropout(p=1.0 - layer.dropout_keep))
        features = layer.units
    modules.append(nn.Linear(features, spec.outputs))
    return nn.Sequential(*modules)


def describe(spec: ArchSpec, input_shape: tuple[int, int, int] = INPUT_SHAPE) -> str:
    rows = layer_table(spec, input_shape)
    width = max(len(r.name) for r in rows) + 2
    lines = [f"{'layer':<{width}} {'output':>16} {'parameters':>12}", "-" * (width + 30)]
    lines.append(f"{'input':<{width}} {input_shape!s:>16} {0:>12,}")
    lines += [f"{r.name:<{width}} {r.output_shape!s:>16} {r.parameters:>12,}" for r in rows]
    lines.append("-" * (width + 30))
    lines.append(f"{'total':<{width}} {'':>16} {sum(r.parameters for r in rows):>12,}")
    return "\n".join(lines)
