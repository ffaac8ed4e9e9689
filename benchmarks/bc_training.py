"""Training throughput (images/s) of the Lightning path against a bare PyTorch loop.

Same model, same data (a demonstration split, memory-mapped), same batch size and optimizer,
the same number of batches after a warm-up, alternated over several rounds (best of each), so a
change in the machine's speed does not favour either.
Target: Lightning ≥ 90 % of the bare loop. Also times data loading alone, to show it is not
the bottleneck. Without --dataset it uses (collecting it if missing) a small one of 8 source
episodes of 20 s, in the project's data/ directory.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import lightning as L
import torch
from torch.utils.data import DataLoader

from gfpas.models.arch import ArchSpec
from gfpas.models.cloning import BehaviouralCloning
from gfpas.models.data import DemoDataModule, FrameDataset, channel_statistics


def model_for(name: str, mean, std) -> BehaviouralCloning:
    import yaml

    spec = yaml.safe_load(
        (Path(__file__).resolve().parents[1] / "conf/model" / f"{name}.yaml").read_text()
    )
    return BehaviouralCloning(ArchSpec.from_dict(spec).to_dict(), mean, std)


def bare_loop(model, loader, batches: int) -> float:
    optimizer = model.configure_optimizers()
    model.train()
    seen, started = 0, None
    for index, batch in enumerate(_cycle(loader)):
        if index == 2:
            started, seen = time.perf_counter(), 0
        if index == batches + 2:
            break
        optimizer.zero_grad()
        loss = model._losses(batch)["total"]
        loss.backward()
        optimizer.step()
        seen += len(batch[0])
    return seen / (time.perf_counter() - started)


def _cycle(loader):
    while True:
        yield from loader


class Throughput(L.Callback):
    def __init__(self) -> None:
        self.seen, self.started = 0, None

    def on_train_batch_start(self, trainer, module, batch, index):
        if trainer.global_step == 2:
            self.started, self.seen = time.perf_counter(), 0

    def on_train_batch_end(self, trainer, module, outputs, batch, index):
        if self.started is not None:
            self.seen += len(batch[0])

    def rate(self) -> float:
        return self.seen / (time.perf_counter() - self.started)


def lightning_loop(model, loader, batches: int) -> float:
    meter = Throughput()
    trainer = L.Trainer(max_steps=batches + 2, logger=False, enable_checkpointing=False,
                        enable_progress_bar=False, enable_model_summary=False, callbacks=[meter],
                        limit_val_batches=0, accelerator="cpu", devices=1)  # fmt: skip
    trainer.fit(model, train_dataloaders=loader)
    return meter.rate()


def loading_only(loader, batches: int) -> float:
    seen, started = 0, time.perf_counter()
    for index, batch in enumerate(_cycle(loader)):
        if index == batches:
            break
        seen += len(batch[0])
    return seen / (time.perf_counter() - started)


def default_dataset() -> Path:
    from hydra import compose, initialize_config_dir

    import gfpas.app
    from gfpas.demonstrations import ensure_dataset

    overrides = ["task=collect", "preset=smoke", "task.train_episodes=8", "task.episode_s=20"]
    with initialize_config_dir(config_dir=str(gfpas.app.CONF_DIR), version_base="1.3"):
        cfg = compose(config_name="config", overrides=overrides)
    return ensure_dataset(cfg.task, cfg.seed, cfg.paths.data_dir)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", type=Path, help="a data/demos/<hash> directory")
    parser.add_argument("--model", default="bojarski")
    parser.add_argument("--batches", type=int, default=40)
    parser.add_argument("--batch-size", type=int, default=64)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    if args.dataset is None:
        args.dataset = default_dataset()
    torch.manual_seed(0)
    data = DemoDataModule(args.dataset, batch_size=args.batch_size)
    mean, std = channel_statistics(data.splits["train"])
    loader = DataLoader(
        FrameDataset(data.splits["train"]), batch_size=args.batch_size, shuffle=True
    )
    load = loading_only(loader, args.batches)
    bare = lightning = 0.0
    for _ in range(args.rounds):
        bare = max(bare, bare_loop(model_for(args.model, mean, std), loader, args.batches))
        lightning = max(
            lightning, lightning_loop(model_for(args.model, mean, std), loader, args.batches)
        )
    print(f"bc training: model={args.model}, batch {args.batch_size}, {args.batches} batches, "
          f"best of {args.rounds} alternated rounds, "
          f"{torch.get_num_threads()} threads, dataset {args.dataset.name}")  # fmt: skip
    print(f"{'path':<22} {'images/s':>9}")
    print(f"{'data loading only':<22} {load:>9.0f}")
    print(f"{'bare PyTorch loop':<22} {bare:>9.0f}")
    print(f"{'Lightning':<22} {lightning:>9.0f}")
    print(f"Lightning / bare: {lightning / bare:.2f} (target >= 0.90); "
          f"loading / bare: {load / bare:.1f}x headroom")  # fmt: skip


if __name__ == "__main__":
    main()
