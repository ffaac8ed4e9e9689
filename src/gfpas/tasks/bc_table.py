"""task=bc_table: Table 2 in markdown from the store's task=bc runs at this preset."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

from mlflow.tracking import MlflowClient
from omegaconf import DictConfig

from gfpas.report.bc_table import latest_bc_runs, paper_results, table2_markdown
from gfpas.tracking.git import git_commit
from gfpas.tracking.run import tracking_uri

log = logging.getLogger(__name__)


@dataclass
class BcTableTaskConfig:
    name: str = "bc_table"
    output: str = "${paths.root_dir}/reports/table2_${preset.name}.md"


def run(cfg: DictConfig) -> str:
    runs = latest_bc_runs(MlflowClient(tracking_uri(cfg)), cfg.preset.name)
    if not runs:
        raise LookupError(
            f"no finished task=bc runs at preset={cfg.preset.name} in {tracking_uri(cfg)}: "
            f"run `python -m gfpas task=bc model=<name> preset={cfg.preset.name}` first"
        )
    commit, _ = git_commit()
    text = table2_markdown(runs, paper_results(cfg.paths.paper_results), cfg.preset.name, commit)
    output = Path(cfg.task.output)
    output.parent.mkdir(parents=True, exist_ok=True)
    output.write_text(text)
    log.info("wrote %s", output)
    print(text)
    return text
