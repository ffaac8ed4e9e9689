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
# "💡 Tip: ... litlogger", "`Trainer.fit` stopped: `max_epochs=2` reached.").
CHATTY_LOGGERS = ("lightning.pytorch", "lightning.fabric", "torch._export")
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
    for message, category in LIBRARY_WARNINGS:
        warnings.filterwarnings("ignore", message=message, category=category)
    # Read by MLflow at each download: task=report and load_model would draw a bar per file.
    os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")
