"""Behavioural cloning: regress (steering, throttle, brake) from frames, one MSE each.

The total loss is their sum (the paper's "total loss"); R1, the reward the architecture search
maximises, is −(minimum validation total loss over the last 5 epochs).
"""

from __future__ import annotations

import io
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import lightning as L
import torch
from lightning.pytorch.callbacks import Callback
from lightning.pytorch.plugins.io import TorchCheckpointIO
from torch import nn

from gfpas.checksums import checksum_path, read_checked, write_checked
from gfpas.driving.actions import LABELS
from gfpas.driving.frame import CameraSpec
from gfpas.models.arch import ArchSpec
from gfpas.models.augment import augment_frames
from gfpas.models.builder import INPUT_SHAPE, build
from gfpas.models.data import epoch_seed


def r1(validation_losses: Sequence[float], window: int = 5) -> float:
    """R1 = −min(validation total loss over the last `window` epochs)."""
    if not validation_losses:
        raise ValueError("R1 needs at least one epoch of validation losses")
    return -float(min(validation_losses[-window:]))


class LossHistory(Callback):
    """The total training and validation loss of each epoch, in order."""

    def __init__(self) -> None:
        self.val_total: list[float] = []
        self.train_total: list[float] = []

    def on_validation_epoch_end(self, trainer, pl_module) -> None:
        if not trainer.sanity_checking:
            self.val_total.append(float(trainer.callback_metrics["val_total_mse"]))

    def on_train_epoch_end(self, trainer, pl_module) -> None:
        self.train_total.append(float(trainer.callback_metrics["train_total_mse"]))

    def state_dict(self) -> dict:
        return {"val_total": self.val_total, "train_total": self.train_total}

    def load_state_dict(self, state: dict) -> None:
        self.val_total = list(state["val_total"])
        self.train_total = list(state.get("train_total", []))


class EpochSeeding(Callback):
    """Seeds torch's global generator (dropout's) from (seed, epoch) as each training epoch
    starts: a checkpoint does not hold that generator's state, so without this a resumed
    training would draw other dropout masks than the uninterrupted one."""

    def __init__(self, seed: int) -> None:
        self.seed = seed

    def on_train_epoch_start(self, trainer, pl_module) -> None:
        torch.manual_seed(epoch_seed(self.seed, trainer.current_epoch))


class BehaviouralCloning(L.LightningModule):
    def __init__(
        self,
        arch: dict,
        channel_mean: list[float],
        channel_std: list[float],
        lr: float = 1e-3,
        input_shape: tuple[int, int, int] = INPUT_SHAPE,
        cosine_epochs: int = 0,
        augment: dict | None = None,
    ) -> None:
        """`cosine_epochs` > 0: the learning rate decays from `lr` to 0 along a half cosine
        over that many epochs (stepped per epoch); 0 keeps it constant. `augment` (an
        AugmentConfig as a dict): training frames are redrawn under its ranges; None trains on
        them as they are."""
        super().__init__()
        # Plain types only, so checkpoints load with weights_only=True.
        self.save_hyperparameters()
        self.spec = ArchSpec.from_dict(arch)
        self.net = build(self.spec, tuple(input_shape))
        self.register_buffer(
            "mean", torch.tensor(channel_mean, dtype=torch.float32).view(1, 3, 1, 1)
        )
        self.register_buffer("std", torch.tensor(channel_std, dtype=torch.float32).view(1, 3, 1, 1))
        self.loss = nn.MSELoss()

    def forward(self, frames: torch.Tensor, augmented: bool = False) -> torch.Tensor:
        """uint8 (N, H, W, 3) frames → (N, 3) predictions (steering, throttle, brake);
        `augmented`: the frames redrawn under `augment` first (training only)."""
        # contiguous(): on a channels-last view, torch 2.13's CPU backward of a 1x1 convolution
        # with stride > 1 segfaults (a search child hit it); NCHW memory avoids that kernel.
        x = frames.permute(0, 3, 1, 2).float().contiguous()
        if augmented and self.hparams.get("augment"):
            x = augment_frames(x, self.hparams.augment, CameraSpec().gauge_rows)
        return self.net((x - self.mean) / self.std)

    def _losses(self, batch, augmented: bool = False) -> dict[str, torch.Tensor]:
        frames, labels = batch
        predictions = self(frames, augmented)
        losses = {name: self.loss(predictions[:, i], labels[:, i]) for i, name in enumerate(LABELS)}
        losses["total"] = sum(losses.values())
        return losses

    def _log(self, stage: str, losses: dict[str, torch.Tensor], batch_size: int) -> None:
        for name, value in losses.items():
            self.log(f"{stage}_{name}_mse", value, on_step=False, on_epoch=True,
                     batch_size=batch_size, prog_bar=name == "total")  # fmt: skip

    def training_step(self, batch, batch_index):
        losses = self._losses(batch, augmented=True)
        self._log("train", losses, len(batch[0]))
        return losses["total"]

    def validation_step(self, batch, batch_index):
        self._log("val", self._losses(batch), len(batch[0]))

    def test_step(self, batch, batch_index):
        self._log("test", self._losses(batch), len(batch[0]))

    def split_losses(self, loader) -> dict[str, float]:
        """MSE of each label and their total over a whole split (frame-weighted)."""
        sums = torch.zeros(len(LABELS), dtype=torch.float64)
        count = 0
        was_training = self.training
        self.eval()
        with torch.no_grad():
            for frames, labels in loader:
                errors = (self(frames).double() - labels.double()) ** 2
                sums += errors.sum(dim=0)
                count += len(frames)
        self.train(was_training)
        losses = {name: float(sums[i] / count) for i, name in enumerate(LABELS)}
        losses["total"] = sum(losses.values())
        return losses

    def configure_optimizers(self):
        optimizer = torch.optim.Adam(self.parameters(), lr=self.hparams.lr)
        if not self.hparams.get("cosine_epochs"):
            return optimizer
        # Stepped by Lightning at each epoch's end; its state is in last.ckpt, so a resumed
        # training continues the schedule where it was.
        schedule = torch.optim.lr_scheduler.CosineAnnealingLR(
            optimizer, T_max=self.hparams.cosine_epochs
        )
        return {"optimizer": optimizer, "lr_scheduler": schedule}


def _serialized(checkpoint: dict[str, Any]) -> bytes:
    buffer = io.BytesIO()
    torch.save(checkpoint, buffer)
    return buffer.getvalue()


def save_policy(model: BehaviouralCloning, path: Path) -> Path:
    """Write `model` as a checkpoint that :func:`load_policy_checkpoint` (and so task=evaluate)
    loads; atomically, with its checksum beside it."""
    path = Path(path)
    checkpoint = {
        "state_dict": model.state_dict(),
        "hyper_parameters": dict(model.hparams),
        "pytorch-lightning_version": L.__version__,
    }
    write_checked(path, _serialized(checkpoint))
    return path


def load_policy_checkpoint(
    path: Path, remedy: str, map_location: str | None = None
) -> BehaviouralCloning:
    """The policy in BehaviouralCloning checkpoint `path`, once the file matches its checksum;
    DamagedCheckpointError naming it and saying `remedy` if not."""
    data = io.BytesIO(read_checked(path, remedy))
    return BehaviouralCloning.load_from_checkpoint(
        data, map_location=map_location, weights_only=True
    )


class ChecksummedCheckpointIO(TorchCheckpointIO):
    """Lightning's checkpoint files (last.ckpt) written atomically with their checksum, and
    refused on resume, with `remedy`, if they no longer match it."""

    def __init__(self, remedy: str) -> None:
        super().__init__()
        self.remedy = remedy

    def save_checkpoint(
        self, checkpoint: dict[str, Any], path: str | Path, storage_options: Any = None
    ) -> None:
        if storage_options is not None:  # as Lightning's own: a local file takes none
            raise TypeError(f"{type(self).__name__} takes no storage_options")
        write_checked(Path(path), _serialized(checkpoint))

    def load_checkpoint(
        self,
        path: str | Path,
        map_location: Callable | None = lambda storage, loc: storage,
        weights_only: bool | None = None,
    ) -> dict[str, Any]:
        data = io.BytesIO(read_checked(Path(path), self.remedy))
        return torch.load(data, map_location=map_location, weights_only=weights_only)

    def remove_checkpoint(self, path: str | Path) -> None:
        super().remove_checkpoint(path)
        checksum_path(Path(path)).unlink(missing_ok=True)
