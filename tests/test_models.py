"""Search space, ArchSpec, builder and parameter counts (paper Table 1, Table 2's networks)."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from omegaconf import OmegaConf

from gfpas import schema
from gfpas.models.arch import ArchSpec, ConvLayer, FcLayer
from gfpas.models.builder import ArchitectureError, build, describe, parameter_count
from gfpas.models.space import SearchSpace
from gfpas.tasks import run_task

PAPER = SearchSpace()


def spec_of(make_cfg, model: str) -> ArchSpec:
    return ArchSpec.from_dict(
        OmegaConf.to_container(make_cfg(f"model={model}").model, resolve=True)
    )


def real_count(spec: ArchSpec) -> int:
    return sum(p.numel() for p in build(spec).parameters())


def test_bojarski_is_pilotnet_with_exactly_252241_parameters(make_cfg):
    spec = spec_of(make_cfg, "bojarski")
    assert parameter_count(spec) == real_count(spec) == 252_241
    assert [c.filters for c in spec.conv] == [24, 36, 48, 64, 64]
    assert [f.units for f in spec.fc] == [100, 50, 10]


@pytest.mark.parametrize(("model", "paper"), [("small", 228_227), ("large", 2_198_723)])
def test_small_and_large_stand_ins_lie_in_table_1_within_2_percent(make_cfg, model, paper):
    spec = spec_of(make_cfg, model)
    spec.validate(PAPER)
    assert abs(parameter_count(spec) - paper) / paper < 0.02
    assert real_count(spec) == parameter_count(spec)


def random_spec(rng: np.random.Generator, space: SearchSpace) -> ArchSpec:
    def pick(choices):
        return choices[int(rng.integers(len(choices)))]

    conv = [
        ConvLayer(pick(space.conv.filter_height), pick(space.conv.filter_width),
                  pick(space.conv.stride_height), pick(space.conv.stride_width),
                  pick(space.conv.filters), pick(space.conv.max_pool),
                  pick(space.conv.dropout_keep))
        for _ in range(int(rng.integers(1, 4)))
    ]  # fmt: skip
    fc = [
        FcLayer(pick(space.fc.units), pick(space.fc.dropout_keep))
        for _ in range(int(rng.integers(0, 3)))
    ]
    return ArchSpec(conv, fc)


def test_counts_match_the_real_module_for_random_table_1_architectures():
    rng = np.random.default_rng(0)
    checked = collapsed = 0
    while checked < 25:
        spec = random_spec(rng, PAPER)
        try:
            expected = parameter_count(spec)
        except ArchitectureError:
            collapsed += 1
            continue
        spec.validate(PAPER)
        assert real_count(spec) == expected, spec.canonical()
        checked += 1


def test_built_networks_map_frames_to_three_outputs_with_keep_probabilities():
    spec = ArchSpec([ConvLayer(5, 5, 2, 2, 16, 2, 0.7)], [FcLayer(32, 0.3)])
    net = build(spec)
    import torch

    assert net(torch.zeros(2, 3, 66, 200)).shape == (2, 3)
    dropouts = [m.p for m in net if isinstance(m, torch.nn.Dropout)]
    assert dropouts == pytest.approx([0.3, 0.7])  # p = 1 - keep


def test_a_collapsing_architecture_is_rejected_with_its_reason():
    spec = ArchSpec(
        [ConvLayer(7, 7, 3, 3, 16), ConvLayer(7, 7, 3, 3, 16), ConvLayer(7, 7, 3, 3, 16)]
    )
    with pytest.raises(
        ArchitectureError, match=r"conv\[2\] 7x7/3x3: its 5x20 input is smaller than its 7x7 filter"
    ):
        parameter_count(spec)
    with pytest.raises(ArchitectureError):
        build(spec)
    pool = ArchSpec([ConvLayer(7, 7, 3, 3, 16, max_pool=3), ConvLayer(5, 5, 3, 3, 16, max_pool=3)])
    with pytest.raises(
        ArchitectureError, match=r"conv\[1\] max-pool 3: its 1x6 input is smaller than the pool"
    ):
        parameter_count(pool)


def test_collapse_fails_the_config_before_any_training(make_cfg):
    # tiny with a third 7x7 layer: 66 rows → 21 → 10 (pooled 5) → nothing left for 7 rows.
    layer = (
        "{{filter_height:{},filter_width:3,stride_height:{},stride_width:2,filters:8,max_pool:{}}}"
    )
    layers = ",".join(layer.format(*args) for args in ((5, 3, 1), (3, 2, 2), (7, 1, 1)))
    cfg = make_cfg("model=tiny", f"model.conv=[{layers}]")  # fmt: skip
    with pytest.raises(ArchitectureError, match="feature map collapses"):
        schema.validate(cfg)


def test_a_model_outside_its_search_space_is_named(make_cfg):
    cfg = make_cfg("model=small", "model.conv.0.filters=48")
    with pytest.raises(
        ValueError, match=r"conv\[0\]\.filters=48 is not in search space 'paper': allowed \[16, 24"
    ):
        schema.validate(cfg)
    with pytest.raises(ValueError, match="pick search_space=paper"):
        schema.validate(make_cfg("model=small", "search_space=tiny"))


def test_canonical_string_hash_and_yaml_round_trip(make_cfg, tmp_path):
    spec = spec_of(make_cfg, "small")
    assert spec.canonical().startswith("conv3x5/s2x2/n32/p2/k0.7-")
    assert spec.digest() == ArchSpec.from_dict(spec.to_dict()).digest()
    text = spec.to_model_yaml("roundtrip", "paper", note="written by a test")
    loaded = yaml.safe_load(text)
    assert loaded["defaults"] == ["/schema/model@_here_", "_self_"]
    again = ArchSpec.from_dict(loaded)
    assert again == spec and again.canonical() == spec.canonical()
    other = ArchSpec([ConvLayer(3, 3, 1, 1, 16)], [])
    assert other.digest() != spec.digest()


def test_search_space_yaml_is_table_1_and_bad_spaces_are_refused(make_cfg):
    typed = schema.validate(make_cfg())
    assert typed.search_space == PAPER
    assert PAPER.conv.dropout_keep == [0.3, 0.5, 0.7, 1.0]
    with pytest.raises(
        ValueError, match=r"search_space.conv.dropout_keep=\[0.0, 1.0\] is not allowed"
    ):
        schema.validate(make_cfg("search_space.conv.dropout_keep=[0.0,1.0]"))


def test_describe_prints_every_layer_and_the_total(make_cfg, capsys):
    text = run_task(make_cfg("task=describe", "model=bojarski"))
    assert "252,241" in text and "(64, 1, 18)" in text and "(1152,)" in text
    assert describe(spec_of(make_cfg, "large")).endswith(
        f"{parameter_count(spec_of(make_cfg, 'large')):>12,}"
    )
