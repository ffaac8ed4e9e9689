"""A search space of layers (paper Table 1); also the schema of the `search_space/` group.

Table 1's dropout values {0.3, 0.5, 0.7, 1.0} include 1.0, so they are keep probabilities
(TensorFlow style): a layer with keep 0.7 drops 30 % of its units.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class ConvSpace:
    filter_height: list[int] = field(default_factory=lambda: [1, 3, 5, 7])
    filter_width: list[int] = field(default_factory=lambda: [1, 3, 5, 7])
    stride_height: list[int] = field(default_factory=lambda: [1, 2, 3])
    stride_width: list[int] = field(default_factory=lambda: [1, 2, 3])
    filters: list[int] = field(default_factory=lambda: [16, 24, 32, 64, 128, 256])
    max_pool: list[int] = field(default_factory=lambda: [1, 2, 3])
    dropout_keep: list[float] = field(default_factory=lambda: [0.3, 0.5, 0.7, 1.0])


@dataclass
class FcSpace:
    units: list[int] = field(default_factory=lambda: [8, 16, 32, 64, 128, 256, 512])
    dropout_keep: list[float] = field(default_factory=lambda: [0.3, 0.5, 0.7, 1.0])


@dataclass
class SearchSpace:
    name: str = "paper"
    conv: ConvSpace = field(default_factory=ConvSpace)
    fc: FcSpace = field(default_factory=FcSpace)
    max_conv_layers: int = 8
    max_fc_layers: int = 4

    def __post_init__(self) -> None:
        for group in ("conv", "fc"):
            values = getattr(self, group)
            for key, choices in vars(values).items():
                where = f"search_space.{group}.{key}"
                if not choices:
                    raise ValueError(f"{where}=[] is not allowed: give at least one choice")
                if key == "dropout_keep":
                    if any(not 0 < c <= 1 for c in choices):
                        raise ValueError(
                            f"{where}={list(choices)} is not allowed: "
                            "keep probabilities lie in (0, 1]"
                        )
                elif any(int(c) != c or c < 1 for c in choices):
                    raise ValueError(f"{where}={list(choices)} is not allowed: use integers >= 1")
        for key in ("max_conv_layers", "max_fc_layers"):
            if getattr(self, key) < 0:
                raise ValueError(f"search_space.{key}={getattr(self, key)} is not allowed: >= 0")
