"""task=search: architecture search from demonstrations (paper Sec. 3.2).

`task.strategy=es` trains the RNN controller with the gradient-free engine and grows the
child layer by layer; `random` samples the same space and `evolution` runs regularised
(aging) evolution over it, under the same budget of child trainings. Children are trained
once per (ArchSpec, dataset, training config) into a cache shared by all searches; the search
itself checkpoints every iteration and resumes. The best child is exported as a `model/`
config (conf/model/<export_name>.yaml under paths.root_dir).
"""

from __future__ import annotations

import functools
import json
import logging
from contextlib import AbstractContextManager, nullcontext
from pathlib import Path
from typing import Any

import mlflow
from omegaconf import DictConfig, OmegaConf

from gfpas.atomic import atomic_write_text
from gfpas.demonstrations import ensure_dataset
from gfpas.device import lightning_accelerator
from gfpas.es.backends import make_backend
from gfpas.es.checkpoint import Checkpointer
from gfpas.es.config import OptimizerConfig
from gfpas.es.engine import GradientFreeOptimizer
from gfpas.identity import identity
from gfpas.models.arch import ArchSpec
from gfpas.models.data import DemoDataModule, channel_statistics
from gfpas.models.space import SearchSpace
from gfpas.search import grammar
from gfpas.search.children import ChildTrainer, ChildTrainingConfig
from gfpas.search.controller import Controller
from gfpas.search.evaluate import ChildEvaluator, ChildTraining, Evaluator
from gfpas.search.fit import Fit
from gfpas.search.halving import HalvingEvaluator
from gfpas.search.loop import (
    Budget,
    ChildUsed,
    Exploration,
    Growth,
    Observer,
    SearchRecord,
    es_search,
    evolution_search,
    ignore_records,
    random_search,
)
from gfpas.search.reward import RewardConfig
from gfpas.search.tally import Tally
from gfpas.tasks.configs import Strategy
from gfpas.tasks.step_metrics import es_step_metrics
from gfpas.tracking import tags as tag_names
from gfpas.tracking.logged import log_demonstrations
from gfpas.tracking.metrics import log_metrics
from gfpas.tracking.run import tracked_run

log = logging.getLogger(__name__)


def export_model(
    tally: Tally,
    name: str,
    space: SearchSpace,
    root_dir: str,
    note: str,
    paper_network: str | None,
    run_id: str | None,
) -> Path:
    """The best child as `<root_dir>/conf/model/<name>.yaml`, marked as searched by `run_id`
    (None: an untracked search) and as the paper's `paper_network` (if not None); written
    atomically."""
    spec = ArchSpec.from_dict(tally.best["spec"])
    path = Path(root_dir) / "conf" / "model" / f"{name}.yaml"
    path.parent.mkdir(parents=True, exist_ok=True)
    text = spec.to_model_yaml(
        name, search_space=space.name, note=note, paper_network=paper_network, searched_by=run_id
    )
    atomic_write_text(path, text)
    return path


def log_search_record(record: SearchRecord) -> None:
    """The search loops' records as metrics: an iteration or draw at step = its index (es: with
    the engine's `es/*` and the centre's child as a tag), a child at step = trainings used."""
    if isinstance(record, ChildUsed):
        log_metrics(
            {
                "search/training_reward": record.evaluation.reward,
                "search/training_best_reward": record.best_reward,
                "search/training_child_epochs": record.child_epochs,
            },
            step=record.index,
        )
        return
    evaluation, tally = record.evaluation, record.tally
    nan = float("nan")
    log_metrics(
        {
            **(es_step_metrics(*record.es) if record.es is not None else {}),
            "search_iteration/reward": evaluation.reward,
            "search_iteration/r1": nan if evaluation.r1 is None else evaluation.r1,
            "search_iteration/r2": nan if evaluation.r2 is None else evaluation.r2,
            "search_iteration/depth": record.depth,
            "search_iteration/best_reward": tally.best_reward,
            "search_iteration/child_trainings": len(tally.trainings),
            "search_iteration/cache_hits": tally.cache_hits,
        },
        step=record.step,
    )
    if record.es is not None and mlflow.active_run() is not None:
        mlflow.set_tag(tag_names.SEARCH_CURRENT_ARCH, evaluation.arch)


def decoding_fit(cfg: DictConfig) -> Fit | None:
    """The trainability test decoding applies (task.trainable_only), or None."""
    if not cfg.task.trainable_only:
        return None
    reward_cfg: RewardConfig = OmegaConf.to_object(cfg.reward)
    return Fit(OmegaConf.to_object(cfg.search_space), reward_cfg.param_budget)


def run_strategy(
    cfg: DictConfig, evaluator: Evaluator, state_dir: Path, observe: Observer = ignore_records
) -> Tally:
    """The search `cfg.task.strategy` names, scored by `evaluator` (trained children, or the
    benchmark's surrogate), resuming from and checkpointing to `state_dir`; its records go to
    `observe` (task=search: `log_search_record`)."""
    task = cfg.task
    space: SearchSpace = OmegaConf.to_object(cfg.search_space)
    max_depth = task.max_depth or grammar.max_depth(space)
    fit = decoding_fit(cfg)
    if task.strategy is Strategy.es:
        optimizer_cfg: OptimizerConfig = OmegaConf.to_object(cfg.optimizer)
        return es_search(
            Controller(space, OmegaConf.to_object(task.controller), fit),
            GradientFreeOptimizer(optimizer_cfg),
            evaluator,
            Budget(task.child_trainings, task.max_iterations),
            Growth(task.start_depth, max_depth, task.window, task.tolerance, task.patience),
            OmegaConf.to_object(task.locality),
            cfg.seed,
            Checkpointer(state_dir),
            cfg.progress_every_s,
            observe,
            Exploration(task.screen, task.restarts, task.elitist),
        )
    # As many draws as the ES makes evaluations in its iterations (2K + 1 each).
    per_iteration = 2 * cfg.optimizer.population + 1
    draws = Budget(task.child_trainings, task.max_iterations * per_iteration)
    # With workers, as many draws made ahead (and their children trained at once) as an ES
    # iteration trains at most; serial: none, every child trains in this process.
    lookahead = 0 if cfg.evaluation.backend.value == "serial" else per_iteration
    if task.strategy is Strategy.random:
        return random_search(
            space,
            evaluator,
            draws,
            max_depth,
            cfg.seed,
            state_dir,
            cfg.progress_every_s,
            observe,
            lookahead,
            fit,
        )
    evolution = OmegaConf.to_object(task.evolution)
    if evolution.population >= task.child_trainings:
        # Its first population is random draws: it would never mutate (preset=quick's 20).
        log.warning(
            "task.evolution.population=%d is not below task.child_trainings=%d: the first "
            "population's random draws use the whole budget, so this evolution is random search",
            evolution.population,
            task.child_trainings,
        )
    return evolution_search(
        space,
        evaluator,
        draws,
        max_depth,
        evolution,
        cfg.seed,
        state_dir,
        cfg.progress_every_s,
        observe,
        lookahead,
        fit,
    )


def run(cfg: DictConfig) -> dict[str, Any]:
    task = cfg.task
    # The nodes are structured (their schemas are in the defaults), so these are dataclasses.
    space: SearchSpace = OmegaConf.to_object(cfg.search_space)
    reward_cfg: RewardConfig = OmegaConf.to_object(cfg.reward)
    child_cfg: ChildTrainingConfig = OmegaConf.to_object(task.child)
    root = ensure_dataset(task.data, cfg.seed, cfg.paths.data_dir, cfg.progress_every_s)
    container = OmegaConf.to_container(cfg, resolve=True, enum_to_str=True)
    # The optimizer too for random search: its population sets the number of draws.
    keys = ("task", "reward", "search_space", "optimizer", "seed")
    state_dir = Path(cfg.paths.state_dir) / "search" / identity(cfg, keys)
    strategy = container["task"]["strategy"]
    halving = task.halving
    tags = {
        tag_names.SEARCH_STRATEGY: strategy,
        **(
            {tag_names.SEARCH_HALVING: f"{halving.epochs} epochs, keep {halving.keep}"}
            if halving.epochs
            else {}
        ),
        tag_names.SEARCH_SPACE: space.name,
        tag_names.NOISE: container["optimizer"]["noise"],
        tag_names.ESTIMATOR: container["optimizer"]["estimator"],
        tag_names.NOISE_SCALE: str(cfg.optimizer.scale),
        tag_names.DATASET: root.name,
    }
    name = f"search-{strategy}{'-halving' if halving.epochs else ''}-{space.name}"
    with tracked_run(cfg, run_name=name, tags=tags, state_dir=state_dir) as run_id:
        # Start over only under the run's lock on the state directory (a run of this config
        # may be live); the shared child cache stays.
        if not cfg.resume:
            for name in (
                "es_state.npz",
                "random_state.json",
                "evolution_state.json",
                "halving.json",
            ):
                (state_dir / name).unlink(missing_ok=True)
        # Children train on train and are scored on val; the test split stays unused.
        log_demonstrations(root, ("train", "val"))
        stats = channel_statistics(DemoDataModule(root).splits["train"], seed=cfg.seed)
        cache_dir = Path(cfg.paths.state_dir) / "search" / "children"
        accelerator = lightning_accelerator(cfg.device.value)
        trainer_args = (root, stats, child_cfg, cache_dir, cfg.seed, accelerator)
        trainer = ChildTrainer(*trainer_args)
        with _child_backend(cfg, functools.partial(ChildTraining, *trainer_args)) as backend:
            evaluator: Evaluator = ChildEvaluator(trainer, reward_cfg, backend)
            if halving.epochs:
                screen = ChildEvaluator(trainer, reward_cfg, backend, epochs=halving.epochs)
                evaluator = HalvingEvaluator(
                    screen, evaluator, halving.keep, state_dir / "halving.json"
                )
            tally = run_strategy(cfg, evaluator, state_dir, observe=log_search_record)
        result = _finish(cfg, tally, space, strategy, run_id)
    return result


def _child_backend(cfg: DictConfig, setup: functools.partial) -> AbstractContextManager:
    """Where children train: on `evaluation.backend`'s workers, the new children of an ES
    iteration (or of random search's next draws, or evolution's first population) at once;
    serial: one after another in this process (no backend)."""
    backend = cfg.evaluation.backend.value
    if backend == "serial":
        return nullcontext(None)
    return make_backend(backend, cfg.evaluation.workers, cfg.evaluation.ray_address, setup)


def _finish(
    cfg: DictConfig, tally: Tally, space: SearchSpace, strategy: str, run_id: str | None
) -> dict[str, Any]:
    result: dict[str, Any] = {
        "run_id": run_id,
        "child_trainings": len(tally.trainings),
        "cache_hits": tally.cache_hits,
        "decisions": tally.decisions,
    }
    if mlflow.active_run() is not None:
        mlflow.log_text(json.dumps(tally.trainings, indent=1), "search/trainings.json")
        mlflow.log_text(json.dumps(tally.iterations, indent=1), "search/iterations.json")
        if tally.best is not None:
            mlflow.set_tag(tag_names.SEARCH_BEST_ARCH, tally.best["arch"])
        mlflow.log_text("\n".join(tally.decisions) + "\n", "search/decisions.txt")
    if tally.best is None:
        log.warning("search trained no child within its budget: nothing to export")
        return result
    best = tally.best
    log_metrics(
        {
            "search/final_best_reward": best["reward"],
            "search/final_best_r1": best["r1"],
            "search/final_best_params": best["r2"],
            "search/final_child_trainings": len(tally.trainings),
            "search/final_child_epochs": tally.child_epochs,
            "search/final_full_trainings": sum(t["status"] == "trained" for t in tally.trainings),
        }
    )
    result.update(
        best_reward=best["reward"],
        best_r1=best["r1"],
        best_params=best["r2"],
        best_arch=best["arch"],
    )
    log.info(
        "best child %s: reward %.5f, R1 %.5f, %s parameters, after %d child trainings",
        best["arch"],
        best["reward"],
        best["r1"],
        f"{best['r2']:,}",
        len(tally.trainings),
    )
    if cfg.task.export_name:
        note = (
            f"Exported by task=search ({strategy}, preset {cfg.preset.name}, "
            f"run {run_id}): reward {best['reward']:.5f}, R1 {best['r1']:.5f}"
        )
        path = export_model(
            tally,
            cfg.task.export_name,
            space,
            cfg.paths.root_dir,
            note,
            cfg.task.export_paper_network,
            run_id,
        )
        if mlflow.active_run() is not None:
            mlflow.log_artifact(str(path), "model")
        log.info("exported the best child as model=%s (%s)", cfg.task.export_name, path)
        result["exported"] = str(path)
    return result
