"""The project's one MLflow store: an absolute URI for every process of a run or sweep."""

from __future__ import annotations

import os
from pathlib import Path
from urllib.parse import urlparse

from mlflow.tracking import MlflowClient

_PACKAGE_CHECKOUT_ROOT = Path(__file__).resolve().parents[3]


def project_root() -> str:
    """GFPAS_ROOT if set, else the source checkout this package runs from, else the cwd."""
    if os.environ.get("GFPAS_ROOT"):
        return str(Path(os.environ["GFPAS_ROOT"]).resolve())
    if (_PACKAGE_CHECKOUT_ROOT / "pyproject.toml").exists():
        return str(_PACKAGE_CHECKOUT_ROOT)
    return str(Path.cwd())


def checkout_root() -> str:
    """The source checkout this package runs from (else the cwd), whatever GFPAS_ROOT says."""
    if (_PACKAGE_CHECKOUT_ROOT / "pyproject.toml").exists():
        return str(_PACKAGE_CHECKOUT_ROOT)
    return str(Path.cwd())


def absolute_tracking_uri(uri: str, base: str | Path) -> str:
    """Make a relative sqlite or file URI absolute against `base`.

    MLflow resolves `sqlite:///mlflow.db` against the current directory at call time, and Hydra
    jobs may run elsewhere; pinning one absolute URI keeps a whole sweep in one store.
    """
    base = Path(base)
    if uri.startswith("sqlite:///"):
        path = uri[len("sqlite:///") :]
        if not path.startswith("/"):
            return f"sqlite:///{(base / path).resolve()}"
        return uri
    parsed = urlparse(uri)
    if parsed.scheme in ("", "file"):
        path = Path(parsed.path if parsed.scheme else uri)
        return (path if path.is_absolute() else (base / path).resolve()).as_uri()
    return uri


def ensure_experiment(client: MlflowClient, name: str, artifact_root: str | Path) -> str:
    """The id of experiment `name`, created with its artifacts under `artifact_root`."""
    experiment = client.get_experiment_by_name(name)
    if experiment is not None:
        return experiment.experiment_id
    location = (Path(artifact_root).resolve() / name).as_uri()
    try:
        return client.create_experiment(name, artifact_location=location)
    except Exception:
        # Two jobs of a parallel sweep may race to create it; the loser reads the winner's.
        experiment = client.get_experiment_by_name(name)
        if experiment is None:
            raise
        return experiment.experiment_id
