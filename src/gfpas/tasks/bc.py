"""task=bc: behavioural cloning of `model` on the demonstrations, then closed-loop driving.

The dataset it needs is built first if it is not on disk (task=collect with `task.data`).
Per-epoch losses go to the project's MLflow run (no Lightning logger, so no second run);
checkpoints live in state/bc/<hash of model + task>/ and a killed run resumes from last.ckpt.
"""

from __future__ import annotations

import json
import logging
from dataclasses import asdict
from pathlib import Path
from typing import Any

import lightning as L
from lightning.pytorch.callbacks import ModelCheckpoint
from omegaconf import DictConfig, OmegaConf

from gfpas.demonstrations import ensure_dataset
from gfpas.device import lightning_accelerator
from gfpas.driving.dataset import episode_seed
from gfpas.models.augment import AugmentConfig
from gfpas.models.balance import BalanceConfig
from gfpas.models.builder import parameter_count
from gfpas.models.cloning import (
    BehaviouralCloning,
    ChecksummedCheckpointIO,
    EpochSeeding,
    LossHistory,
    r1,
)
from gfpas.models.closed_loop import drive_policy, network_policy
from gfpas.models.dagger import relabelled_shard
from gfpas.models.data import DemoDataModule, channel_statistics
from gfpas.progress import ProgressLine
from gfpas.schema import model_spec
from gfpas.tracking import tags as tag_names
from gfpas.tracking.logged import DEMO_SPLITS, log_demonstrations, log_policy, version_tags
from gfpas.tracking.metrics import log_metrics
from gfpas.tracking.run import tracked_run
from gfpas.trained import RESULT_FILE, retrain_remedy, state_dir_of

log = logging.getLogger(__name__)


class EpochMetrics(LossHistory):
    """The loss history (in the checkpoint, so R1 survives a resume), each epoch's losses
    sent to the active MLflow run, and a progress line."""

    def __init__(self, progress: ProgressLine) -> None:
        super().__init__()
        self.progress = progress

    def on_train_epoch_end(self, trainer, pl_module) -> None:
        super().on_train_epoch_end(trainer, pl_module)
        metrics = {
            f"bc/{k}": float(v) for k, v in trainer.callback_metrics.items() if k.endswith("_mse")
        }
        log_metrics(metrics, step=trainer.current_epoch)
        self.progress.update(
            trainer.current_epoch + 1,
            train_total_mse=self.train_total[-1],
            val_total_mse=self.val_total[-1] if self.val_total else float("nan"),
        )


def drive(
    model: BehaviouralCloning, domain: dict, episodes: int, seed: int, progress_every_s: float
) -> dict[str, float]:
    """Closed-loop: `episodes` driven by the network; the paper warns MSE is not driving."""
    metrics = drive_policy(model, domain, episodes, seed, 0, progress_every_s).metrics
    keys = ("episodes", "crash_free_pct", "crashes", "crashes_per_km", "lane_violations_per_km")
    return {f"bc/eval_{k}": metrics[k] for k in (*keys, "km", "reward_pct")}


def _trainer(
    max_epochs: int,
    state_dir: Path,
    history: EpochMetrics,
    seed: int,
    verbose: bool,
    accelerator: str,
) -> L.Trainer:
    return L.Trainer(
        max_epochs=max_epochs,
        accelerator=accelerator,
        devices=1,
        logger=False,
        callbacks=[
            # last.ckpt rewritten after every epoch (monitor=None keeps only the latest).
            ModelCheckpoint(
                dirpath=state_dir, filename="last", save_top_k=1, enable_version_counter=False
            ),
            history,
            # With the datamodule's EpochShuffle, epoch e's randomness is a function of
            # (seed, e): a resumed training repeats the uninterrupted one exactly.
            EpochSeeding(seed),
        ],
        # last.ckpt with its checksum, and a resume refused from one damaged since.
        plugins=[ChecksummedCheckpointIO(retrain_remedy(state_dir))],
        enable_model_summary=False,
        # Lightning's bars redraw per batch; by default EpochMetrics' one line per epoch.
        enable_progress_bar=verbose,
        num_sanity_val_steps=0,
    )


def run(cfg: DictConfig) -> dict[str, Any]:
    task = cfg.task
    spec = model_spec(cfg.model)
    params = parameter_count(spec)
    root = ensure_dataset(task.data, cfg.seed, cfg.paths.data_dir, cfg.progress_every_s)
    state_dir = state_dir_of(cfg)
    tags = {
        **tag_names.model_tags(cfg.model),
        tag_names.ARCH: spec.digest(),
        tag_names.DATASET: root.name,
    }
    with tracked_run(
        cfg, run_name=f"bc-{cfg.model.name}", tags=tags, state_dir=state_dir
    ) as run_id:
        L.seed_everything(cfg.seed, workers=True, verbose=False)
        log_demonstrations(root, DEMO_SPLITS)
        balance = BalanceConfig(**task.balance) if task.balance.share > 0 else None
        data = DemoDataModule(root, task.batch_size, task.num_workers, cfg.seed, balance=balance)
        mean, std = channel_statistics(data.splits["train"], seed=cfg.seed)
        epochs = task.epochs + task.dagger.rounds * task.dagger.epochs
        cosine_epochs = epochs if task.lr_schedule == "cosine" else 0
        augment = AugmentConfig(**task.augment)
        model = BehaviouralCloning(
            spec.to_dict(),
            mean,
            std,
            lr=task.lr,
            cosine_epochs=cosine_epochs,
            augment=asdict(augment) if augment.enabled else None,
        )
        history = EpochMetrics(
            ProgressLine(epochs, f"bc {cfg.model.name} epochs", every_s=cfg.progress_every_s)
        )
        last = state_dir / "last.ckpt"
        if last.exists():
            log.info("resuming behavioural cloning from %s", last)
        accelerator = lightning_accelerator(cfg.device.value)
        trainer = _trainer(task.epochs, state_dir, history, cfg.seed, cfg.verbose, accelerator)
        trainer.fit(
            model, datamodule=data, ckpt_path=last if last.exists() else None, weights_only=True
        )
        relabelled = []
        for round_ in range(1, task.dagger.rounds + 1):
            # The policy as it is after the previous round drives; the expert labels it. A
            # resumed run finds the round's shard on disk and its epochs in last.ckpt.
            source = {
                **OmegaConf.to_container(task.data.source, resolve=True),
                "episode_s": float(task.data.episode_s),
            }
            first = 3_000_000 + 1_000 * round_
            seeds = [
                episode_seed(cfg.seed, "train", first + k) for k in range(task.dagger.episodes)
            ]
            shard = state_dir / "dagger" / f"round-{round_:02d}"
            record = relabelled_shard(network_policy(model), source, seeds, shard, first)
            relabelled.append(shard)
            log.info(
                "DAgger round %d: %d frames relabelled by the expert (%d of %d episodes crashed)",
                round_,
                record["frames"],
                record["crashed_episodes"],
                len(seeds),
            )
            data = DemoDataModule(
                root,
                task.batch_size,
                task.num_workers,
                cfg.seed,
                extra_train=tuple(relabelled),
                balance=balance,
            )
            # The drive left the network in eval mode; Lightning keeps a module's mode, and
            # training on in eval mode would switch dropout off.
            model.train()
            trainer = _trainer(
                task.epochs + round_ * task.dagger.epochs,
                state_dir,
                history,
                cfg.seed,
                cfg.verbose,
                accelerator,
            )
            trainer.fit(model, datamodule=data, ckpt_path=last, weights_only=True)
        tested = trainer.test(model, datamodule=data, verbose=False)[0]
        metrics = {f"bc/{k}": float(v) for k, v in tested.items()}
        train = {
            f"bc/{k}": float(v)
            for k, v in trainer.callback_metrics.items()
            if k.startswith("train_")
        }
        metrics.update(train)
        metrics.update(
            {
                "bc/params": params,
                "bc/r1": r1(history.val_total),
                "bc/val_total_mse_min": min(history.val_total),
            }
        )
        if task.eval_episodes:
            domain = OmegaConf.to_container(cfg.domain, resolve=True, enum_to_str=True)
            metrics.update(drive(model, domain, task.eval_episodes, cfg.seed, cfg.progress_every_s))
        log_metrics(metrics)
        log_policy(model, f"{cfg.model.name}-bc", version_tags(cfg))
        (state_dir / RESULT_FILE).write_text(json.dumps({"run_id": run_id, **metrics}))
    log.info(
        "bc %s (%s parameters): val total MSE %.4f, test %.4f, R1 %.4f",
        cfg.model.name,
        f"{params:,}",
        metrics["bc/val_total_mse_min"],
        metrics["bc/test_total_mse"],
        metrics["bc/r1"],
    )
    return {"run_id": run_id, "checkpoint": str(last), **metrics}
