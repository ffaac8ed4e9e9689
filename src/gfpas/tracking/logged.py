"""What MLflow's UI shows beside a run's metrics: the demonstrations it used (dataset inputs)
and the policy it produced (a loadable, registered PyTorch model).

Both are no-ops without an active run (tracking.enabled=false).
"""

from __future__ import annotations

import logging
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path

import lightning as L
import mlflow
import mlflow.pytorch
import numpy as np
import torch
from mlflow.data.dataset_source_registry import resolve_dataset_source
from mlflow.data.meta_dataset import MetaDataset
from mlflow.exceptions import MlflowException
from mlflow.models import ModelSignature
from mlflow.types import ColSpec, Schema, TensorSpec
from omegaconf import DictConfig
from torch import nn

import gfpas
from gfpas.tracking import tags as tag_names
from gfpas.tracking.params import config_hash

log = logging.getLogger(__name__)

# The artifact name of a run's policy: `runs:/<run id>/policy` loads it.
POLICY_ARTIFACT = "policy"
FRAME_SHAPE = (66, 200, 3)
CONTROLS = ("steering", "throttle", "brake")
# The splits of a demonstration dataset, each an MLflow dataset input of the runs that use it.
DEMO_SPLITS = ("train", "val", "test")
# URI schemes MLflow resolves to a logged model.
MODEL_URI_SCHEMES = ("runs:/", "models:/")


def _frames_spec() -> TensorSpec:
    return TensorSpec(np.dtype(np.uint8), (-1, *FRAME_SHAPE), "frames")


def policy_signature() -> ModelSignature:
    """uint8 (N, 66, 200, 3) camera frames in; steering, throttle, brake out.

    The input is one unnamed tensor, the form MLflow's PyTorch flavour serves; the outputs are
    named columns (MLflow documents outputs and does not enforce them).
    """
    frames = TensorSpec(np.dtype(np.uint8), (-1, *FRAME_SHAPE))
    return ModelSignature(
        inputs=Schema([frames]), outputs=Schema([ColSpec("float", name) for name in CONTROLS])
    )


def log_demonstrations(root: Path, contexts: Sequence[str]) -> None:
    """Log the demonstration dataset at `root` as one MLflow dataset input per split, so the
    runs table's Dataset column names it: name demos-<hash>-<split>, digest the dataset hash
    (its directory name), source its path, context the split."""
    if mlflow.active_run() is None:
        return
    root = Path(root).resolve()
    with warnings.catch_warnings():
        # Two artifact-source classes both claim local paths; MLflow picks the local one.
        warnings.simplefilter("ignore", UserWarning)
        source = resolve_dataset_source(str(root))
    labels = TensorSpec(np.dtype(np.float32), (-1, len(CONTROLS)), "labels")
    schema = Schema([_frames_spec(), labels])
    for context in contexts:
        dataset = MetaDataset(
            source, name=f"demos-{root.name}-{context}", digest=root.name, schema=schema
        )
        mlflow.log_input(dataset, context=context)


def log_policy(
    policy: nn.Module, registered_name: str, version_tags: Mapping[str, str] | None = None
) -> str | None:
    """Log `policy` (uint8 frames → controls) as the run's MLflow PyTorch model `policy` and
    register it as a new version of `registered_name`; the `runs:/` URI, or None untracked.

    Pickled (not torch.export's pt2, MLflow's default here): the exported program fixes the
    batch size of the input example, and the pickled module is the gfpas class itself, so
    `mlflow.pytorch.load_model` returns a policy that task=evaluate and `drive_policy` drive.
    Loading it needs gfpas installed, as the requirements say.
    """
    run = mlflow.active_run()
    if run is None:
        return None
    policy = policy.eval()
    example = np.zeros((1, *FRAME_SHAPE), dtype=np.uint8)
    info = mlflow.pytorch.log_model(
        policy,
        name=POLICY_ARTIFACT,
        signature=policy_signature(),
        input_example=example,
        serialization_format="pickle",
        # Listed, not inferred: inference reloads the model in a subprocess (seconds).
        pip_requirements=[
            f"torch=={torch.__version__}",
            f"lightning=={L.__version__}",
            f"gfpas=={gfpas.__version__}",
        ],
    )
    # Registered through the client: mlflow's fluent registration prints to stderr on its own.
    client = mlflow.MlflowClient()
    try:
        client.create_registered_model(registered_name)
    except MlflowException as error:
        if error.error_code != "RESOURCE_ALREADY_EXISTS":
            raise
    version = client.create_model_version(
        registered_name,
        source=info.model_uri,
        run_id=run.info.run_id,
        tags=dict(version_tags or {}),
        model_id=info.model_id,
    )
    log.info(
        "logged the policy as runs:/%s/%s, registered as %s version %s",
        run.info.run_id,
        POLICY_ARTIFACT,
        registered_name,
        version.version,
    )
    return f"runs:/{run.info.run_id}/{POLICY_ARTIFACT}"


def version_tags(cfg: DictConfig) -> dict[str, str]:
    """Tags of a registered policy version: the study, preset and config that made it."""
    return {
        tag_names.STUDY: str(cfg.tracking.experiment),
        tag_names.PRESET: str(cfg.preset.name),
        tag_names.CONFIG_HASH: config_hash(cfg),
    }


def is_model_uri(reference: str) -> bool:
    return reference.startswith(MODEL_URI_SCHEMES)


def load_policy(uri: str) -> nn.Module:
    """The policy logged at an MLflow model URI (`runs:/<id>/policy`, `models:/<name>/<v>`)."""
    return mlflow.pytorch.load_model(uri, map_location="cpu")
