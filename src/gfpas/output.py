"""What a gfpas command prints: its own log lines and progress lines, not the libraries' chatter.

By default the libraries' start-up lines (Lightning's accelerator report and tips), MLflow's
artifact-download bars and warnings that say nothing about the user's run are silenced;
`verbose=true` shows all of it. Lightning's per-batch bars are switched by the trainers
themselves (`enable_progress_bar=cfg.verbose`).
"""

from __future__ import annotations

import logging
import os
import warnings

# Loggers whose INFO lines are library start-up chatter ("GPU available: False, used: False",
# "💡 Tip: ... litlogger", "`Trainer.fit` stopped: `max_epochs=2` reached."). The leaves, not
# the packages: Lightning sets its package loggers to INFO when it is imported (later, lazily).
CHATTY_LOGGERS = tuple(
    f"{package}.utilities.rank_zero"
    for package in (
        "lightning.pytorch",
        "pytorch_lightning",
        "lightning.fabric",
        "lightning_fabric",
    )
)
# (message regex, category): warnings about the libraries, not about the run.
LIBRARY_WARNINGS: tuple[tuple[str, type[Warning]], ...] = (
    # MLflow 3.18's store against SQLAlchemy 2.1 (MLflow's code, not a gfpas query).
    (r"The ``noload`` loader strategy is deprecated", DeprecationWarning),
    # gfpas keeps its run record (mlflow_run.json) beside the checkpoints on purpose.
    (r"Checkpoint directory .* exists and is not empty", UserWarning),
    # Lightning 2.6 against torch 2.13's pytree.
    (r"`isinstance\(treespec, LeafSpec\)` is deprecated", Warning),
)


def configure_output(verbose: bool) -> None:
    """Silence the libraries' chatter unless `verbose`; call once, before the task runs."""
    if verbose:
        return
    for name in CHATTY_LOGGERS:
        logging.getLogger(name).setLevel(logging.WARNING)
    # MLflow sets its own loggers' level from this at import (it is imported later, lazily):
    # at INFO it reports creating and migrating the store's tables.
    os.environ.setdefault("MLFLOW_LOGGING_LEVEL", "WARNING")
    logging.getLogger("mlflow").setLevel(logging.WARNING)
    # gfpas pickles its policies on purpose (the pt2 format fixes the batch size; see
    # gfpas.tracking.logged), and MLflow warns at every pickled model.
    logging.getLogger("mlflow.pytorch").setLevel(logging.ERROR)
    for message, category in LIBRARY_WARNINGS:
        warnings.filterwarnings("ignore", message=message, category=category)
    # Read by MLflow at each download: task=report and load_model would draw a bar per file.
    os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")
