"""Structured configs for every config group, registered in Hydra's ConfigStore.

Each YAML file under conf/ names its schema in its defaults list, so a misspelt key or a
value of the wrong type fails at composition; range checks run in the dataclasses'
`__post_init__` when :func:`validate` builds them, before any work starts.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from gfpas.driving.domains import DomainConfig
from gfpas.es.config import OptimizerConfig
from gfpas.models.arch import ArchSpec, ConvLayer, FcLayer
from gfpas.models.builder import parameter_count
from gfpas.models.space import SearchSpace
from gfpas.search.reward import RewardConfig
from gfpas.tasks.configs import TASK_CONFIGS, check_paper_network, check_plain_name
from gfpas.tracking.git import is_tracked

# The configs the checkout ships: Hydra's primary config directory.
CONF_DIR = Path(__file__).resolve().parents[2] / "conf"


def preset_names() -> list[str]:
    """The presets the checkout ships, conf/preset/*.yaml: what `preset=` and the scripts'
    `--preset` accept."""
    return sorted(path.stem for path in (CONF_DIR / "preset").glob("*.yaml"))


class Backend(str, Enum):
    serial = "serial"
    process = "process"
    ray = "ray"


class Device(str, Enum):
    """Where torch runs (gfpas.device): a GPU when torch sees one, the CPU, or a GPU."""

    auto = "auto"
    cpu = "cpu"
    cuda = "cuda"


@dataclass
class PathsConfig:
    # Resolved by the `gfpas.project_root` resolver: GFPAS_ROOT, else the source checkout.
    root_dir: str = "${gfpas.project_root:}"
    # Checkpoints and stage outputs, keyed by the config hash of the run that made them.
    state_dir: str = "${paths.root_dir}/state"
    # Stage outputs that later tasks read (demonstrations), keyed by the config that made them.
    data_dir: str = "${paths.root_dir}/data"
    # The paper's figures, for side-by-side reports (shared/ lies beside the source checkout).
    paper_results: str = "${gfpas.checkout_root:}/../shared/reference/paper_results.yaml"

    def __post_init__(self) -> None:
        # An empty root (`paths.root_dir=` with nothing after it, or an unset shell variable)
        # would put state/, data/ and mlflow.db at the filesystem's root (Hydra has made its
        # run folder, outputs/, by the time this runs).
        for key in ("root_dir", "state_dir", "data_dir"):
            value = getattr(self, key)
            if not value.strip():
                raise ValueError(
                    f"paths.{key}={value!r} is not allowed: give a folder, or leave "
                    f"paths.root_dir out for the checkout (or GFPAS_ROOT)"
                )


@dataclass
class TrackingConfig:
    enabled: bool = True
    # A relative sqlite/file URI is made absolute against paths.root_dir.
    uri: str = "${oc.env:MLFLOW_TRACKING_URI,sqlite:///${paths.root_dir}/mlflow.db}"
    artifact_root: str = "${paths.root_dir}/mlartifacts"
    experiment: str = "${task.name}"
    # The experiment's description in the UI (what the study is, which paper table it fills);
    # empty: the task's default, set once.
    description: str = ""


@dataclass
class EvaluationConfig:
    backend: Backend = Backend.serial
    workers: int = 2
    # evaluation.backend=ray: "local" (a Ray instance started in the job), "auto" (a running
    # cluster found on this machine), or a cluster's address (ray://host:10001, host:6379).
    ray_address: str = "local"

    def __post_init__(self) -> None:
        self.backend = Backend(self.backend)
        if self.workers < 1:
            raise ValueError(f"evaluation.workers={self.workers!r} is not allowed: must be >= 1")


@dataclass
class PresetConfig:
    """One switch that scales every task (sizes, epochs, iterations)."""

    name: str = MISSING
    es_iterations: int = MISSING
    es_dim: int = MISSING
    collect_train_episodes: int = MISSING
    collect_val_episodes: int = MISSING
    collect_test_episodes: int = MISSING
    collect_episode_s: float = MISSING
    # The steering noise injected while demonstrating (task.data.noise.steering_std of the
    # tasks that read demonstrations; docs/driving.md, "Noise injection").
    collect_steering_std: float = MISSING
    expert_eval_episodes: int = MISSING
    bc_epochs: int = MISSING
    bc_eval_episodes: int = MISSING
    bc_dagger_rounds: int = MISSING
    bc_dagger_episodes: int = MISSING
    # Closed-loop episodes of task=evaluate (Table 2's driving columns).
    evaluate_episodes: int = MISSING
    search_child_trainings: int = MISSING
    search_ablation_child_trainings: int = MISSING
    # Aging evolution's population (its first this many children are random draws): below
    # search_child_trainings, or evolution is random search.
    search_evolution_population: int = MISSING
    search_iterations: int = MISSING
    search_child_epochs: int = MISSING
    # Epochs a search child trains beyond search_child_epochs per layer after its first.
    search_child_epochs_per_layer: int = MISSING
    # Frames of the train / val splits a search child sees; null for all of them.
    search_child_train_frames: int | None = MISSING
    search_child_val_frames: int | None = MISSING
    adapt_iterations: int = MISSING
    adapt_episode_s: float = MISSING
    adapt_centre_episodes: int = MISSING
    # The adaptation studies' design (+experiment=four_case and adapt_settings read these):
    # the layers adapted (null: all, N: the last N), the calibrated action change (null: the
    # optimizer's own scale), the antithetic pairs a step and the step size.
    adapt_last_layers: int | None = MISSING
    adapt_action_change_pct: float | None = MISSING
    adapt_population: int = MISSING
    adapt_step_size: float = MISSING

    def __post_init__(self) -> None:
        for key in ("es_iterations", "es_dim", "collect_episode_s", "expert_eval_episodes"):
            if getattr(self, key) < 1:
                raise ValueError(
                    f"preset.{key}={getattr(self, key)!r} is not allowed: must be >= 1"
                )


@dataclass
class ModelConfig:
    """A `model/` config: an ArchSpec with a name, and the search space it must lie in."""

    name: str = MISSING
    search_space: str | None = None
    conv: list[ConvLayer] = field(default_factory=list)
    fc: list[FcLayer] = field(default_factory=list)
    outputs: int = 3
    # The paper's network this model is in the report (Table 2's rows, the four-case study's
    # "large"): bojarski, small or large; null for none of them.
    paper_network: str | None = None
    # The search run that exported this config; null: written by hand (the shipped stand-ins).
    searched_by: str | None = None

    def __post_init__(self) -> None:
        check_paper_network("model.paper_network", self.paper_network)
        # The head alone would train a linear map of the pixels, not the network asked for.
        if not self.conv and not self.fc:
            raise ValueError(
                "model.conv=[] is not allowed with model.fc=[]: give the model at least one "
                "conv or fc layer"
            )
        self.spec().check()

    def spec(self) -> ArchSpec:
        return ArchSpec(conv=list(self.conv), fc=list(self.fc), outputs=self.outputs)


def model_spec(model: DictConfig) -> ArchSpec:
    """The network a composed `model` config describes: the one way from config to ArchSpec
    (through ModelConfig, so its checks run)."""
    if OmegaConf.get_type(model) is not ModelConfig:
        model = OmegaConf.merge(OmegaConf.structured(ModelConfig), model)
    return OmegaConf.to_object(model).spec()


MAX_SEED = 2**32 - 1


@dataclass
class Config:
    task: Any = MISSING
    optimizer: OptimizerConfig = MISSING
    preset: PresetConfig = MISSING
    # The domain that single-domain tasks (expert_eval, evaluate, adapt) drive in.
    domain: DomainConfig = MISSING
    model: ModelConfig = MISSING
    search_space: SearchSpace = MISSING
    reward: RewardConfig = MISSING
    evaluation: EvaluationConfig = field(default_factory=EvaluationConfig)
    # Where BC and the search's children train and adaptation's population acts; cuda fails at
    # the task's start when torch sees no GPU. Not part of any identity: a run may
    # resume on another device (float results then differ in the last bits).
    device: Device = Device.auto
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    paths: PathsConfig = field(default_factory=PathsConfig)
    seed: int = 0
    # Continue from a checkpoint of the same config if one exists.
    resume: bool = True
    # Skip the run if the store holds a FINISHED run of the same config (same config hash):
    # how `make reproduce-tables` reuses completed stages.
    reuse_finished: bool = False
    progress_every_s: float = 5.0
    # Library output too: Lightning's per-batch bars and start-up lines, MLflow's download
    # bars, warnings gfpas filters by default (see gfpas.output).
    verbose: bool = False

    def __post_init__(self) -> None:
        # Episode seeds come from numpy's SeedSequence (no negatives) and Lightning seeds
        # numpy's legacy generator (32 bits).
        if not 0 <= self.seed <= MAX_SEED:
            raise ValueError(f"seed={self.seed!r} is not allowed: must be in [0, {MAX_SEED}]")


def _share_the_config_store(self: ConfigStore, memo: dict) -> ConfigStore:
    return self


def register() -> None:
    # Hydra deep-copies its config repository, and with it the ConfigStore singleton and every
    # schema in it, each time it builds a cached repository: 95 times (1.4 s) for `--help`,
    # which lists every group. The store is never changed through a copy (Hydra deep-copies a
    # node when it loads one), so the copies may share it.
    ConfigStore.__deepcopy__ = _share_the_config_store  # type: ignore[attr-defined]
    cs = ConfigStore.instance()
    cs.store(name="config_schema", node=Config)
    # Kept out of the user-facing groups, so `optimizer=?` lists only real choices.
    cs.store(group="schema", name="optimizer", node=OptimizerConfig)
    cs.store(group="schema", name="preset", node=PresetConfig)
    cs.store(group="schema", name="domain", node=DomainConfig)
    cs.store(group="schema", name="model", node=ModelConfig)
    cs.store(group="schema", name="search_space", node=SearchSpace)
    cs.store(group="schema", name="reward", node=RewardConfig)
    for name, schema in TASK_CONFIGS.items():
        cs.store(group="schema", name=name, node=schema)


def validate(cfg: DictConfig) -> Config:
    """Build the typed config, running every range check; raises ValueError naming the key.

    The model must build on the paper's input (no collapsing feature map) and, if it names a
    search space, lie inside the selected one. Names that become paths must be plain names,
    and a search may not export under the name of a model the checkout ships.
    """
    # Before the rest: tracking.experiment and the state and output folders interpolate it,
    # and their errors would name them rather than the key that was set.
    check_plain_name("task.name", str(cfg.task.name))
    try:
        typed = OmegaConf.to_object(cfg)
    except ValueError as error:
        if isinstance(error, OmegaConfBaseException):
            raise  # OmegaConf's own errors name the full key already
        message = _named_where_it_sits(cfg, str(error))
        if message is None:
            raise
        raise ValueError(message) from error
    # Checked here, not in TrackingConfig: OmegaConf builds the schema's default first, with
    # `${task.name}` unresolved. The experiment's artifacts go in a folder of this name.
    check_plain_name("tracking.experiment", typed.tracking.experiment)
    spec = typed.model.spec()
    parameter_count(spec)  # ArchitectureError, with the layer and shapes, before any work
    if typed.model.search_space is not None:
        if typed.model.search_space != typed.search_space.name:
            raise ValueError(
                f"model={typed.model.name} lies in search space {typed.model.search_space!r} but "
                f"search_space={typed.search_space.name!r} is selected: pick "
                f"search_space={typed.model.search_space}"
            )
        spec.validate(typed.search_space)
    if getattr(typed.task, "export_name", None) is not None:
        _check_export_name(typed.task.export_name, Path(typed.paths.root_dir))
    return typed


def _check_export_name(name: str, root_dir: Path) -> None:
    """Refuse an export that would overwrite or shadow a shipped model config.

    A search writes `<root_dir>/conf/model/<name>.yaml`. With root_dir at the checkout that is
    the shipped configs' own folder: writing a name git tracks would overwrite a shipped file
    (an earlier export there, untracked, may be rewritten). Elsewhere it lands in a folder
    that Hydra searches before the checkout's (hydra_plugins/gfpas_searchpath), where it would
    stand in for the shipped config of that name.
    """
    shipped = CONF_DIR / "model" / f"{name}.yaml"
    if not (shipped.exists() and is_tracked(shipped)):
        return
    at_checkout = root_dir.resolve() == CONF_DIR.parent
    effect = "overwriting it" if at_checkout else f"model={name} loading the export instead"
    raise ValueError(
        f"task.export_name={name!r} is not allowed: it would shadow the shipped "
        f"model={name} ({shipped}), {effect}; pick a name that no config in "
        f"{shipped.parent} has"
    )


def _failing_node(node: DictConfig, path: str, message: str) -> tuple[DictConfig, str]:
    """The deepest structured node under `node` (itself at `path`, and failing with `message`)
    that fails with `message` when built alone, and its path."""
    for key, child in node.items_ex(resolve=False):
        if not (
            isinstance(child, DictConfig) and dataclasses.is_dataclass(OmegaConf.get_type(child))
        ):
            continue
        try:
            OmegaConf.to_object(child)
        except ValueError as error:
            if str(error) == message:
                return _failing_node(child, f"{path}.{key}" if path else str(key), message)
    return node, path


def _named_where_it_sits(cfg: DictConfig, message: str) -> str | None:
    """`message`, a check's error, with its key moved to where the failing node sits; None if
    it already names that place (or names no field of the node).

    A dataclass's checks name their keys from where it usually sits: CollectTaskConfig says
    `task.train_episodes`, but task=bc nests it as `task.data` and task=adapt as
    `task.bc.data`, where `task.train_episodes` does not exist. The dataclass cannot know
    where OmegaConf builds it, so the node is found here, after the fact.
    """
    node, path = _failing_node(cfg, "", message)
    schema = OmegaConf.get_type(node)
    key = re.match(r"[A-Za-z_][\w.]*(?==)", message)
    if key is None or not dataclasses.is_dataclass(schema):
        return None
    names = {f.name for f in dataclasses.fields(schema)}
    # Where the check thinks the node sits: the key up to the first field of the node, so a
    # key below a field (domain.road_settings.highway.lanes) keeps the rest as it is.
    parts = key.group().split(".")
    prefix = next((".".join(parts[:i]) for i in range(1, len(parts)) if parts[i] in names), None)
    if prefix is None or prefix == path:
        return None
    # Every key of the node the message names (the failing one, and any it is compared with).
    written = rf"(?<![\w.]){re.escape(prefix)}\.(?=(?:{'|'.join(names)})\b)"
    return re.sub(written, f"{path}.", message)
