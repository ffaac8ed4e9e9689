"""Every config group composes into its schema; bad overrides fail naming key and choices."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from hydra.errors import ConfigCompositionException
from omegaconf import OmegaConf
from omegaconf.errors import ConfigAttributeError, ConfigKeyError, ValidationError

import gfpas.app
from gfpas import schema
from gfpas.__main__ import _multirun_flag_last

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


@pytest.mark.parametrize("experiment", options("experiment"))
def test_every_experiment_composes_with_its_sweep(make_cfg, experiment):
    cfg = make_cfg(f"+experiment={experiment}", "preset=smoke")
    schema.validate(cfg)
    assert cfg.tracking.experiment == experiment


def test_presets_scale_the_task(make_cfg):
    smoke, quick = make_cfg("preset=smoke"), make_cfg("preset=quick")
    assert smoke.task.iterations < quick.task.iterations
    assert smoke.task.dim < quick.task.dim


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
    assert listed.split() == ["gaussian", "laplace", "laplace_layer", "rademacher"]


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
