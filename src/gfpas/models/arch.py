"""ArchSpec: conv layers, then fc layers, then a fixed regression head of `outputs` units.

Canonical string (stable across runs and machines), a short hash of it, and a dict/YAML form
that is a `model/` config, so any architecture (a searched one too) can be saved and loaded.
"""

from __future__ import annotations

import hashlib
from dataclasses import asdict, dataclass, field
from typing import Any

import yaml

from gfpas.models.space import SearchSpace


@dataclass
class ConvLayer:
    filter_height: int = 3
    filter_width: int = 3
    stride_height: int = 1
    stride_width: int = 1
    filters: int = 16
    max_pool: int = 1
    dropout_keep: float = 1.0

    def token(self) -> str:
        return (
            f"conv{self.filter_height}x{self.filter_width}/s{self.stride_height}x{self.stride_width}"
            f"/n{self.filters}/p{self.max_pool}/k{self.dropout_keep:g}"
        )


@dataclass
class FcLayer:
    units: int = 64
    dropout_keep: float = 1.0

    def token(self) -> str:
        return f"fc{self.units}/k{self.dropout_keep:g}"


@dataclass
class ArchSpec:
    conv: list[ConvLayer] = field(default_factory=list)
    fc: list[FcLayer] = field(default_factory=list)
    outputs: int = 3

    def canonical(self) -> str:
        return "-".join(
            [*(c.token() for c in self.conv), *(f.token() for f in self.fc), f"out{self.outputs}"]
        )

    def digest(self) -> str:
        return hashlib.sha256(self.canonical().encode()).hexdigest()[:12]

    def check(self) -> None:
        """Raise ValueError naming the first value no network can have, as an override of the
        `model` config spells it (`model.conv.0.stride_height`): sizes, strides and counts
        below 1 (a stride of 0 divides by zero, 0 filters build an empty tensor), keep
        probabilities outside (0, 1]."""
        for kind, layers in (("conv", self.conv), ("fc", self.fc)):
            for index, layer in enumerate(layers):
                for name, value in asdict(layer).items():
                    if name == "dropout_keep":
                        allowed, ok = "a keep probability in (0, 1] (1: no dropout)", 0 < value <= 1
                    else:
                        pooling = " (1: no pooling)" if name == "max_pool" else ""
                        allowed, ok = f"an integer >= 1{pooling}", value >= 1
                    if not ok:
                        raise ValueError(
                            f"model.{kind}.{index}.{name}={value!r} is not allowed: must be "
                            f"{allowed}"
                        )
        if self.outputs < 1:
            raise ValueError(f"model.outputs={self.outputs!r} is not allowed: must be >= 1")

    def to_dict(self) -> dict[str, Any]:
        return {
            "conv": [asdict(c) for c in self.conv],
            "fc": [asdict(f) for f in self.fc],
            "outputs": self.outputs,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ArchSpec:
        return cls(
            conv=[ConvLayer(**dict(c)) for c in data.get("conv", [])],
            fc=[FcLayer(**dict(f)) for f in data.get("fc", [])],
            outputs=int(data.get("outputs", 3)),
        )

    def to_model_yaml(
        self, name: str, search_space: str | None = None, note: str = "", **labels: str | None
    ) -> str:
        """A `conf/model/<name>.yaml` that `task=bc model=<name>` trains as is; `labels` are
        further model keys (paper_network, searched_by)."""
        header = f"# {note}\n" if note else ""
        body = {"name": name, "search_space": search_space, **self.to_dict(), **labels}
        schema = "defaults:\n  - /schema/model@_here_\n  - _self_\n\n"
        return header + schema + yaml.safe_dump(body, sort_keys=False)

    def validate(self, space: SearchSpace) -> None:
        """Raise ValueError naming the first layer and key whose value lies outside `space`."""
        if len(self.conv) > space.max_conv_layers:
            raise ValueError(
                f"{len(self.conv)} conv layers is not allowed: search space {space.name!r} allows "
                f"at most {space.max_conv_layers}"
            )
        if len(self.fc) > space.max_fc_layers:
            raise ValueError(
                f"{len(self.fc)} fc layers is not allowed: search space {space.name!r} allows at "
                f"most {space.max_fc_layers}"
            )
        for kind, layers, choices in (("conv", self.conv, space.conv), ("fc", self.fc, space.fc)):
            for index, layer in enumerate(layers):
                for key, value in asdict(layer).items():
                    allowed = list(getattr(choices, key))
                    if value not in allowed:
                        raise ValueError(
                            f"{kind}[{index}].{key}={value!r} is not in search space "
                            f"{space.name!r}: allowed {allowed}"
                        )
