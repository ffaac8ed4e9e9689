"""Every config group composes into its schema; bad overrides fail naming key and choices."""

from __future__ import annotations

import dataclasses
import itertools
import os
import re
import subprocess
import sys
from enum import Enum
from pathlib import Path
from typing import Any

import pytest
import yaml
from hydra import compose, initialize_config_dir
from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.errors import ConfigCompositionException
from omegaconf import DictConfig, ListConfig, OmegaConf
from omegaconf.errors import ConfigAttributeError, ConfigKeyError, ValidationError

import gfpas.app
from gfpas import schema
from gfpas.__main__ import _multirun_flag_last
from gfpas.tasks.configs import BcTaskConfig

CONF = Path(gfpas.app.CONF_DIR)


def options(group: str) -> list[str]:
    return sorted(p.stem for p in (CONF / group).glob("*.yaml"))


@pytest.mark.parametrize("optimizer", options("optimizer"))
@pytest.mark.parametrize("preset", options("preset"))
def test_every_optimizer_and_preset_composes_and_validates(make_cfg, optimizer, preset):
    cfg = make_cfg(f"optimizer={optimizer}", f"preset={preset}")
    typed = schema.validate(cfg)
    option = yaml.safe_load((CONF / "optimizer" / f"{optimizer}.yaml").read_text())
    assert typed.optimizer.noise.value == option["noise"]
    assert typed.preset.name == preset


@pytest.mark.parametrize("task", options("task"))
def test_every_task_composes_and_validates(make_cfg, task):
    typed = schema.validate(make_cfg(f"task={task}", "preset=smoke"))
    assert typed.task.name == task


# The jobs each experiment's sweep (hydra.sweeper.params) is meant to run: every combination
# of these values of these keys, as composed. An experiment without a sweep is one job.
SWEEP_JOBS: dict[str, dict[str, list[Any]]] = {
    "adapt_settings": {"task.reward_on": [["source"], ["target"], ["source", "target"]]},
    "es_noise_compare": {
        "optimizer.noise": ["laplace", "gaussian", "rademacher"],
        "optimizer.estimator": ["spsa", "es"],
        "task.objective": ["sphere", "noisy_quadratic"],
    },
    "four_case": {"model.name": ["bojarski", "large"], "task.init": ["random", "demo"]},
    "four_case_output_layer": {
        "model.name": ["bojarski", "large"],
        "task.init": ["random", "demo"],
        "task.last_layers": [1],
        "optimizer.population": [16],
    },
    "noise_ablation": {
        "optimizer.noise": ["laplace", "gaussian"],
        "optimizer.estimator": ["es", "spsa"],
        "optimizer.scale": [0.05, 0.1],
    },
    "search_large": {},
    "search_small": {},
}


def _composed_value(cfg: DictConfig, key: str) -> Any:
    value = OmegaConf.select(cfg, key)
    if isinstance(value, Enum):
        return value.value
    return OmegaConf.to_container(value) if isinstance(value, ListConfig) else value


@pytest.mark.parametrize("experiment", options("experiment"))
def test_every_experiment_composes_with_its_sweep(make_cfg, tmp_path, experiment):
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        overrides = [f"+experiment={experiment}", f"paths.root_dir={tmp_path}"]
        with_hydra = compose(config_name="config", overrides=overrides, return_hydra_config=True)
    params = with_hydra.hydra.sweeper.params or {}
    # Split into jobs as `-m` does: Hydra's basic sweeper on "key=values" overrides.
    parsed = OverridesParser.create().parse_overrides([f"{k}={v}" for k, v in params.items()])
    (jobs,) = BasicSweeper.split_arguments(parsed, max_batch_size=None)
    intended = SWEEP_JOBS[experiment]
    composed = []
    for job in jobs:
        cfg = make_cfg(f"+experiment={experiment}", "preset=smoke", *job)
        schema.validate(cfg)
        assert cfg.tracking.experiment == experiment
        composed.append({key: _composed_value(cfg, key) for key in intended})
    combinations = itertools.product(*intended.values())
    expected = [dict(zip(intended, values, strict=True)) for values in combinations]
    assert sorted(composed, key=repr) == sorted(expected, key=repr)


def test_presets_scale_the_task(make_cfg):
    smoke, quick = make_cfg("preset=smoke"), make_cfg("preset=quick")
    assert smoke.task.iterations < quick.task.iterations
    assert smoke.task.dim < quick.task.dim


def test_standard_is_quick_with_more_noisier_demonstrations_and_the_measured_adaptation(make_cfg):
    quick_cfg = make_cfg("preset=quick", "task=bc")
    standard_cfg = make_cfg("preset=standard", "task=bc")
    quick, standard = quick_cfg.preset, standard_cfg.preset
    changed = {key for key in quick if quick[key] != standard[key]}
    adaptation = {
        "adapt_centre_episodes",
        "adapt_iterations",
        "adapt_last_layers",
        "adapt_action_change_pct",
        "adapt_population",
        "adapt_step_size",
    }
    assert changed == {"name", "collect_train_episodes", "collect_steering_std", *adaptation}
    assert standard.collect_train_episodes == 2 * quick.collect_train_episodes
    # The demonstrations' noise is the preset's: twice quick's at standard.
    assert standard_cfg.task.data.noise.steering_std == 2 * quick_cfg.task.data.noise.steering_std
    assert standard.adapt_centre_episodes > quick.adapt_centre_episodes


@pytest.mark.parametrize("experiment", ["four_case", "adapt_settings"])
def test_the_adaptation_studies_take_their_design_from_the_preset(make_cfg, experiment):
    """At standard, four_case and adapt_settings are the output-layer design its report was
    measured with (four_case_output_layer's values); at quick, task=adapt's own defaults."""
    design = ("task.last_layers", "task.action_change_pct", "optimizer.population", "optimizer.a")

    def values(*overrides: str) -> tuple:
        cfg = make_cfg(*overrides)
        return tuple(OmegaConf.select(cfg, key) for key in design)

    standard = values(f"+experiment={experiment}", "preset=standard")
    assert standard == values("+experiment=four_case_output_layer", "preset=standard")
    assert values(f"+experiment={experiment}", "preset=quick") == values(
        "task=adapt", "preset=quick"
    )
    assert standard != values("task=adapt", "preset=standard")
    # A command-line override still beats the preset's design.
    assert values(f"+experiment={experiment}", "preset=standard", "optimizer.population=2")[2] == 2


def test_outputs_and_store_follow_the_root(make_cfg, tmp_path):
    cfg = make_cfg()
    assert cfg.paths.state_dir == f"{tmp_path}/state"
    assert cfg.tracking.uri == f"sqlite:///{tmp_path}/mlflow.db"


def test_unknown_optimizer_lists_the_choices(make_cfg):
    with pytest.raises(ConfigCompositionException) as error:
        make_cfg("optimizer=adagrad")
    text = str(error.value)
    assert "optimizer/adagrad" in text
    for choice in ("gaussian", "laplace", "rademacher"):
        assert choice in text
    listed = text.split("Available options in 'optimizer':")[1].split("Config search path")[0]
    assert listed.split() == ["gaussian", "laplace", "laplace_layer", "rademacher", "search"]


def test_misspelt_key_is_named(make_cfg):
    with pytest.raises(ConfigCompositionException) as error:
        make_cfg("optimizer.scal=0.1")
    assert isinstance(error.value.__cause__, ConfigAttributeError | ConfigKeyError)
    assert "Key 'scal' not in 'OptimizerConfig'" in str(error.value.__cause__)


def test_wrong_type_is_named(make_cfg):
    with pytest.raises(ConfigCompositionException) as error:
        make_cfg("optimizer.population=many")
    assert isinstance(error.value.__cause__, ValidationError)
    assert "optimizer.population" in str(error.value.__cause__)


def test_unknown_enum_value_lists_the_allowed(make_cfg):
    with pytest.raises(ConfigCompositionException) as error:
        make_cfg("optimizer.estimator=fd")
    assert "expected one of [spsa, es]" in str(error.value.__cause__)


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("optimizer.scale=-0.07", "optimizer.scale=-0.07 is not allowed"),
        ("task.dim=0", "task.dim=0 is not allowed"),
        ("evaluation.workers=0", "evaluation.workers=0 is not allowed"),
        # An empty root would put state/, data/ and mlflow.db at the filesystem's root.
        ("paths.root_dir=", "paths.root_dir='' is not allowed: give a folder"),
        ("paths.data_dir=' '", "paths.data_dir=' ' is not allowed: give a folder"),
    ],
)
def test_out_of_range_values_fail_before_any_work(make_cfg, override, message):
    cfg = make_cfg(override)
    with pytest.raises(ValueError, match=message):
        schema.validate(cfg)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        # The search's own nodes: task.controller / task.child (issue 12 said search.*).
        (["task=search", "task.controller.hidden=0"], "task.controller.hidden=0 is not allowed"),
        (["task=search", "task.controller.init_scale=0"], "task.controller.init_scale=0.0 is"),
        (["task=search", "task.child.epochs=0"], "task.child.epochs=0 is not allowed"),
        (["task=search", "task.child.lr=0"], "task.child.lr=0.0 is not allowed"),
        (["task=search", "task.halving.keep=0"], "task.halving.keep=0.0 is not allowed"),
        (["task=search", "task.halving.epochs=-1"], "task.halving.epochs=-1 is not allowed"),
        (
            ["task=search", "preset=quick", "task.halving.epochs=4"],
            r"task.halving.epochs=4 is not allowed with task.child.epochs=4: a screen must",
        ),
        # A config nested in another task's is named where it sits, not where it usually does.
        (["task=search", "task.data.workers=0"], "task.data.workers=0 is not allowed"),
        (["task=bc", "task.data.train_episodes=-1"], "task.data.train_episodes=-1 is not"),
        (["task=adapt", "task.bc.epochs=0"], "task.bc.epochs=0 is not allowed"),
        (["task=adapt", "task.bc.dagger.rounds=-1"], "task.bc.dagger.rounds=-1 is not"),
        (["task=collect", "task.source.episode_s=0"], "task.source.episode_s=0.0 is not"),
        (
            ["task=evaluate", "task.bc.data.noise.correlation=1.0"],
            r"task.bc.data.noise.correlation=1.0 is not allowed",
        ),
        # Where a config sits where its checks expect it, the message is unchanged.
        (["task=bc", "task.dagger.episodes=0"], "task.dagger.episodes=0 is not allowed"),
        (["domain.episode_s=0"], "domain.episode_s=0.0 is not allowed"),
        (["search_space.conv.filters=[0]"], "search_space.conv.filters=.0. is not allowed"),
    ],
)
def test_a_bad_value_names_the_key_it_was_given_at(make_cfg, overrides, message):
    cfg = make_cfg(*overrides)
    with pytest.raises(ValueError, match=message) as error:
        schema.validate(cfg)
    # The key named exists in the composed config: the user can paste it back as an override.
    key = str(error.value).split("=", 1)[0]
    assert OmegaConf.select(cfg, key, throw_on_missing=False) is not None


def test_the_cli_names_the_key_of_a_bad_value(run_cli):
    result = run_cli("task=search", "task.child.epochs=0", check=False)
    assert result.returncode != 0
    assert "task.child.epochs=0 is not allowed: must be >= 1" in result.stderr


# Values that passed composition and failed later (a ZeroDivisionError, torch's error after
# the data was collected, a worker's, iteration 0's) or never (a negative parameter count).
# The message names the key of the last override, then says what is allowed.
@pytest.mark.parametrize(
    ("overrides", "allowed"),
    [
        (["model.conv.0.stride_height=0"], "must be an integer >= 1"),
        (["model.conv.1.stride_width=0"], "must be an integer >= 1"),
        (["model.conv.0.filter_height=0"], "must be an integer >= 1"),
        (["model.conv.2.filter_width=-1"], "must be an integer >= 1"),
        (["model.conv.0.filters=0"], "must be an integer >= 1"),
        (["model.conv.0.filters=-4"], "must be an integer >= 1"),
        (["model.conv.0.max_pool=0"], "must be an integer >= 1 (1: no pooling)"),
        (["model.conv.1.dropout_keep=2"], "must be a keep probability in (0, 1]"),
        (["model.fc.0.units=0"], "must be an integer >= 1"),
        (["model.fc.1.dropout_keep=0"], "must be a keep probability in (0, 1]"),
        (["model.outputs=0"], "must be >= 1"),
        # The head alone: a linear map of the pixels, not a network.
        (["model.fc=[]", "model.conv=[]"], "give the model at least one conv or fc layer"),
        (["seed=-1"], "must be in [0, 4294967295]"),
        (["seed=4294967296"], "must be in [0, 4294967295]"),
        (["domain.road_settings.highway.lanes=0"], "lanes must be an integer >= 1"),
        (["domain.road_settings.rural.vehicles=-1"], "vehicles must be an integer >= 0"),
        (["domain.road_settings.highway.spacing_m=0"], "must be a finite number > 0"),
        (["domain.road_settings.highway.target_speed=nan"], "must be a finite number > 0"),
        (["domain.road_settings.rural.marking_tolerance_m=-0.1"], "a finite number >= 0"),
        (["domain.max_straddle_s=0"], "must be a finite number > 0"),
        (["domain.off_road_margin_m=inf"], "must be a finite number >= 0"),
        (["domain.simulation_frequency=0"], "a positive multiple of policy_frequency"),
        # A road setting of a domain nested in a task's config is named where it sits.
        (["task=collect", "task.source.road_settings.highway.lanes=0"], "an integer >= 1"),
        (["task=adapt", "task.bc.data.target.road_settings.rural.vehicles=-1"], "an integer"),
        (["optimizer.weight_decay=inf"], "weight_decay must be a finite number >= 0"),
        (["optimizer.A=inf"], "A must be a finite number >= 0"),
        (["optimizer.adam_eps=inf"], "adam_eps must be a finite number > 0"),
    ],
)
def test_a_value_no_run_can_use_is_refused_at_composition(make_cfg, overrides, allowed):
    cfg = make_cfg(*overrides)
    with pytest.raises(ValueError) as error:
        schema.validate(cfg)
    message = str(error.value)
    key = overrides[-1].split("=", 1)[0]
    assert re.match(rf"{re.escape(key)}=\S+ is not allowed\b.*: .*{re.escape(allowed)}", message)


def _error_text(result: subprocess.CompletedProcess) -> str:
    """What the CLI printed for a composition error, without Hydra's closing hint."""
    return result.stderr.split("Set the environment variable HYDRA_FULL_ERROR")[0].rstrip()


def test_a_misspelt_key_lists_the_valid_keys(run_cli):
    result = run_cli("task=bc", "task.epoch=3", check=False)
    assert result.returncode != 0
    text = _error_text(result)
    assert "Key 'epoch' not in 'BcTaskConfig'" in text
    fields = ", ".join(f.name for f in dataclasses.fields(BcTaskConfig))
    assert text.endswith(f"valid keys: {fields}"), text


def test_a_misspelt_key_in_a_config_file_lists_the_valid_keys(run_cli, tmp_path):
    # A model config under the project root (as a search exports one), with a typo.
    model = tmp_path / "conf" / "model" / "typo.yaml"
    model.parent.mkdir(parents=True)
    model.write_text("defaults:\n  - /schema/model@_here_\n  - _self_\n\nname: typo\nconvs: []\n")
    result = run_cli("model=typo", check=False)
    assert result.returncode != 0
    text = _error_text(result)
    assert "In 'model/typo'" in text and "Key 'convs' not in 'ModelConfig'" in text
    keys = "name, search_space, conv, fc, outputs, paper_network, searched_by"
    assert text.endswith(f"valid keys: {keys}"), text


@pytest.mark.parametrize(
    ("override", "valid"),
    [
        ("optimizer.scal=0.1", "noise, scale, estimator, population, c, gamma"),
        ("model.conv.0.filter=3", "filter_height, filter_width, stride_height, stride_width"),
        ("domain.road_settings.highwy.lanes=3", "highway, rural"),
    ],
)
def test_a_misspelt_override_lists_the_keys_of_its_node(make_cfg, override, valid):
    with pytest.raises(ConfigCompositionException) as error:
        make_cfg(override)
    # Hydra prints the error, then its cause: the cause ends with the list.
    assert re.search(rf"\n    valid keys: {re.escape(valid)}(, \w+)*$", str(error.value.__cause__))


# What `python -m gfpas` loads on every start, whatever the task: each costs seconds to import
# (torch and Lightning most), so only the task that needs one may load it.
HEAVY_MODULES = ("torch", "lightning", "mlflow", "highway_env")


def _loaded_heavy_modules(code: str, cwd: Path) -> list[str]:
    probe = f"{code}\nprint(*sorted(m for m in {HEAVY_MODULES!r} if m in sys.modules))"
    env = {**os.environ, "GFPAS_ROOT": str(cwd)}
    result = subprocess.run(
        [sys.executable, "-c", probe], cwd=cwd, env=env, capture_output=True, text=True
    )
    assert result.returncode == 0, result.stderr
    return result.stdout.splitlines()[-1].split()


# gfpas.tracking.sweep: Hydra builds its callback (conf/config.yaml) on every start.
@pytest.mark.parametrize("module", ["gfpas.schema", "gfpas.app", "gfpas.tracking.sweep"])
def test_the_start_up_path_loads_no_heavy_library(module, tmp_path):
    assert _loaded_heavy_modules(f"import sys, {module}", tmp_path) == []


def test_task_describe_runs_without_the_heavy_libraries(tmp_path):
    run = "sys.argv = ['gfpas', 'task=describe', 'model=large']\nmain()"
    assert _loaded_heavy_modules(f"import sys\nfrom gfpas.app import main\n{run}", tmp_path) == []


def test_multirun_flag_may_stand_anywhere():
    argv = ["task=es_bench", "-m", "optimizer=laplace,gaussian"]
    assert _multirun_flag_last(argv) == ["task=es_bench", "optimizer=laplace,gaussian", "-m"]
    assert _multirun_flag_last(["+experiment=x", "-m"]) == ["+experiment=x", "-m"]


def test_a_device_that_is_not_one_fails_at_composition(make_cfg):
    assert make_cfg().device.value == "auto"
    with pytest.raises(ConfigCompositionException) as error:
        make_cfg("device=tpu")
    assert "device" in str(error.value.__cause__)
    assert "auto, cpu, cuda" in str(error.value.__cause__).replace("'", "")


def test_the_device_resolves_to_what_torch_sees(monkeypatch):
    import torch

    from gfpas.device import lightning_accelerator, torch_device

    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert torch_device("auto") == torch_device("cpu") == "cpu"
    assert lightning_accelerator("auto") == "cpu"
    # Asking for a GPU where there is none names the key and the way out.
    with pytest.raises(ValueError, match=r"device='cuda' is not allowed here.*device=auto"):
        lightning_accelerator("cuda")
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    assert torch_device("auto") == "cuda" and lightning_accelerator("auto") == "gpu"
    assert torch_device("cpu") == "cpu" and lightning_accelerator("cpu") == "cpu"
