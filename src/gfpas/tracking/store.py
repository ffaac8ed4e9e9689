"""The project's one MLflow store: an absolute URI for every process of a run or sweep."""

from __future__ import annotations

import fcntl
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any
from urllib.parse import urlparse

if TYPE_CHECKING:
    # Only an annotation here: the app imports this module for its root resolvers on every
    # start, and MLflow takes half a second to import.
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


# The stores this process has made sure of: the check costs a query, and is needed once.
_ENSURED: set[str] = set()


def ensure_store(uri: str) -> None:
    """Create the store at `uri` if it does not exist yet, one process at a time.

    MLflow creates a sqlite store's tables by running its schema migrations in whichever
    process first opens it; two processes opening a fresh store together both migrate and one
    dies ("table ... already exists", "duplicate column name"). Under an exclusive lock on
    `<db>.lock` the first creates it and the others, waiting, find it made. Other stores
    (a server, files) need no such care.
    """
    if uri in _ENSURED or not uri.startswith("sqlite:///"):
        return
    from mlflow.tracking import MlflowClient
    from sqlalchemy.exc import DatabaseError

    db = Path(uri[len("sqlite:///") :])
    db.parent.mkdir(parents=True, exist_ok=True)
    with open(db.with_name(f"{db.name}.lock"), "w") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            MlflowClient(uri).search_experiments(max_results=1)
        except DatabaseError as error:  # sqlite's "file is not a database", "malformed", ...
            raise RuntimeError(
                f"tracking store {db} is not a readable sqlite database ({error.orig}): move "
                "it aside (a new store is then made in its place), or point tracking.uri or "
                "MLFLOW_TRACKING_URI at another store"
            ) from error
    _ENSURED.add(uri)


# MLflow 3 opens an experiment on its GenAI landing page unless it is tagged with its kind;
# this kind opens the runs table (the model-training view).
EXPERIMENT_KIND_TAG = "mlflow.experimentKind"
EXPERIMENT_KIND = "custom_model_development"
# The experiment's description, as the UI shows and edits it.
DESCRIPTION_TAG = "mlflow.note.content"
# What an experiment named after a plain task holds, when no `tracking.description` is given.
TASK_DESCRIPTIONS = {
    "collect": "Demonstrations: the expert drives seeded source episodes (train/val) and "
    "target episodes (test); one run per dataset.",
    "expert_eval": "The expert driver's crash-free rate and lane violations per km (the bar "
    "the demonstrations must meet).",
    "bc": "Paper Table 2: behavioural cloning of each network on the demonstrations, with "
    "per-epoch losses and a closed-loop check.",
    "evaluate": "Paper Table 2's driving columns: each policy driven closed-loop for seeded "
    "episodes in the source and the target domain.",
    "es_bench": "The gradient-free engine on its bench objectives (sphere, noisy quadratic).",
    "search": "Architecture search from demonstrations (paper Sec. 3.2).",
    "adapt": "Safe adaptation of a policy in the target domain (paper Sec. 3.3).",
    "report": "The paper's tables and plots built from this store (one run per report).",
}


def default_description(name: str, task: str) -> str:
    """What the experiment of a plain task holds, else a pointer to the command."""
    if name == task and task in TASK_DESCRIPTIONS:
        return TASK_DESCRIPTIONS[task]
    return f"Runs of `python -m gfpas task={task}` logged to experiment {name}."


def ensure_experiment(
    client: MlflowClient,
    name: str,
    artifact_root: str | Path | None,
    task: str,
    description: str = "",
) -> str:
    """The id of experiment `name`, created with its artifacts under `artifact_root` (None: where
    the tracking server puts them, through the server when it serves artifacts), tagged
    so the UI opens on its runs table and shows a description: `description` when given
    (a study's config), else the task's default unless the experiment has one already (one
    edited in the UI is kept).

    The tags are set on an existing experiment too, so a store made before they existed (or
    by hand) gets them.
    """
    experiment = client.get_experiment_by_name(name)
    if experiment is None:
        location = (
            None if artifact_root is None else (Path(artifact_root).resolve() / name).as_uri()
        )
        try:
            experiment_id = client.create_experiment(name, artifact_location=location)
        except Exception:
            # Two jobs of a parallel sweep may race to create it; the loser reads the winner's.
            experiment = client.get_experiment_by_name(name)
            if experiment is None:
                raise
            experiment_id = experiment.experiment_id
    else:
        experiment_id = experiment.experiment_id
    tags = experiment.tags if experiment is not None else {}
    wanted = {EXPERIMENT_KIND_TAG: EXPERIMENT_KIND}
    if description:
        wanted[DESCRIPTION_TAG] = description
    elif DESCRIPTION_TAG not in tags:
        wanted[DESCRIPTION_TAG] = default_description(name, task)
    for key, value in wanted.items():
        if tags.get(key) != value:
            _set_experiment_tag(client, experiment_id, key, value)
    return experiment_id


def _set_experiment_tag(client: MlflowClient, experiment_id: str, key: str, value: str) -> None:
    """Set one experiment tag where parallel jobs may set the same one at once.

    A SQL store inserts a new tag after looking it up, so of two jobs both seeing it absent the
    second meets a unique-key violation (seen on PostgreSQL under six writers). The tag then
    exists; setting it again updates it.
    """
    try:
        client.set_experiment_tag(experiment_id, key, value)
    except Exception:
        if key not in client.get_experiment(experiment_id).tags:
            raise
        client.set_experiment_tag(experiment_id, key, value)


def open_experiment(uri: str, tracking: Any, task: str) -> tuple[MlflowClient, str]:
    """A client of the store at `uri` (created first if new) and the id of the experiment that
    `tracking` (a `tracking` config) names, for a run of `task`."""
    from mlflow.tracking import MlflowClient

    ensure_store(uri)
    client = MlflowClient(uri)
    # A local store keeps artifacts beside it; under a server (http, https) a local path would
    # put each worker's artifacts on its own disk, where other machines cannot read them.
    local = urlparse(uri).scheme in ("", "file", "sqlite")
    experiment_id = ensure_experiment(
        client,
        tracking.experiment,
        tracking.artifact_root if local else None,
        task,
        tracking.description,
    )
    return client, experiment_id
