"""Finding the runs a report is built from, by their tags, in any experiment of the store:
runs made by `make reproduce-tables`, by hand or on a cluster are found alike."""

from __future__ import annotations

import re
from collections.abc import Callable, Hashable
from dataclasses import dataclass

from mlflow.entities import Run, ViewType
from mlflow.exceptions import MlflowException
from mlflow.tracking import MlflowClient

from gfpas.tracking import tags as tag_names


@dataclass(frozen=True)
class Scope:
    """The runs a report reads: those of one preset and, where `seed` is set, of one seed.

    A study runs at one seed, so runs of another seed in the same store (a second seed's
    study, a run by hand) would otherwise stand in for it wherever they are newer. The
    comparison of search strategies runs over several seeds by design and reads them all."""

    preset: str
    seed: int | None = None

    def query(self) -> str:
        clause = f"tags.`{tag_names.PRESET}` = '{self.preset}'"
        return clause if self.seed is None else f"{clause} and params.seed = '{self.seed}'"

    def __str__(self) -> str:
        return f"preset `{self.preset}`" + ("" if self.seed is None else f", seed {self.seed}")


def finished_runs(client: MlflowClient, task: str, scope: Scope, extra: str = "") -> list[Run]:
    """FINISHED runs of `task` in `scope`, newest first (sweep parents excluded)."""
    experiments = [e.experiment_id for e in client.search_experiments(view_type=ViewType.ALL)]
    if not experiments:
        return []
    query = (
        f"tags.`{tag_names.TASK}` = '{task}' and {scope.query()} and "
        "attributes.status = 'FINISHED'" + (f" and {extra}" if extra else "")
    )
    runs = client.search_runs(
        experiments, query, order_by=["attributes.start_time DESC"], max_results=5000
    )
    return [r for r in runs if r.data.tags.get(tag_names.ROLE) != "sweep"]


def newest_by(runs: list[Run], key: Callable[[Run], Hashable]) -> dict[Hashable, Run]:
    """The newest run (runs come newest first) for each value of `key`."""
    newest: dict[Hashable, Run] = {}
    for run in runs:
        newest.setdefault(key(run), run)
    return newest


def resume_chain(client: MlflowClient, run: Run) -> list[Run]:
    """`run` and the runs whose state it carried on from, oldest first.

    A run killed and resumed leaves its history split: the KILLED (or FAILED) run holds the
    steps before the kill, the run that resumed the rest; a run restarted over a finished
    checkpoint logs no steps at all. The chain goes back through `gfpas.resumed_from_run`
    and stops at a run that started over (`resume=false`): what came before it is not part
    of its history.
    """
    chain = [run]
    while (
        chain[-1].data.params.get("resume") != "False"
        and (previous := chain[-1].data.tags.get(tag_names.RESUMED_FROM_RUN)) is not None
        and previous not in {r.info.run_id for r in chain}
    ):
        try:
            chain.append(client.get_run(previous))
        except MlflowException:
            break  # deleted for good, or recorded by a run of another store
    return chain[::-1]


def metric_history(client: MlflowClient, run: Run, key: str) -> tuple[list[int], list[float]]:
    """Steps and values of metric `key` over `run`'s whole resume chain, by step: where runs
    of the chain logged the same step (a resumed run re-doing the step it was killed in), the
    later run's value wins, as the later log within one run does."""
    by_step: dict[int, float] = {}
    for link in resume_chain(client, run):
        logged = client.get_metric_history(link.info.run_id, key)
        for metric in sorted(logged, key=lambda m: (m.step, m.timestamp)):
            by_step[metric.step] = metric.value
    steps = sorted(by_step)
    return steps, [by_step[s] for s in steps]


def tag(run: Run, key: str, default: str = "") -> str:
    """The run's tag `key` (a name from gfpas.tracking.tags)."""
    return run.data.tags.get(key, default)


def network(run: Run) -> str:
    """The paper's network a run's model is in the report (bojarski, small, large), or, for a
    model that is none of them, its config's name."""
    return tag(run, tag_names.PAPER_NETWORK) or tag(run, tag_names.MODEL)


def model_params(run: Run) -> dict[str, str]:
    """The run's model config, as its `model.*` params."""
    return {key: value for key, value in run.data.params.items() if key.startswith("model.")}


# A layer's params: model.conv.<i>.<field>, model.fc.<i>.<field> (an empty list: model.fc).
_LAYER = re.compile(r"model\.(conv|fc)\.\d+\.")


def _layers(params: dict[str, str]) -> set[str]:
    return {match.group(0) for key in params if (match := _LAYER.match(key))}


def same_model(run: Run, other: Run) -> bool:
    """Whether two runs' models are one network: the same layers, and no `model.*` param that
    both logged differs (a field only one logged, added to the schema in between, does not
    tell them apart; a layer only one has does)."""
    mine, theirs = model_params(run), model_params(other)
    return _layers(mine) == _layers(theirs) and all(
        mine[key] == theirs[key] for key in mine.keys() & theirs.keys()
    )


def of_trained_models(runs: list[Run], trained: dict[Hashable, Run]) -> list[Run]:
    """`runs` less those whose model is not the one its network's BC run in `trained` (by
    network) trained: after a stand-in changes, its older evaluations and adaptations are
    of another network and must not sit beside the new one's BC figures. A network with no
    BC run keeps all its runs."""
    return [r for r in runs if network(r) not in trained or same_model(r, trained[network(r)])]


def origin(run: Run) -> str:
    """Which config played the run's network: `model=<name>`, searched by which run or
    written by hand (the shipped stand-ins)."""
    searched_by = tag(run, tag_names.SEARCHED_BY)
    how = f"exported by search run `{searched_by[:8]}`" if searched_by else "shipped"
    return f"model={tag(run, tag_names.MODEL)} ({how})"


def networks_note(runs: list[Run]) -> str:
    """A table note naming the config each network of `runs` was."""
    played = sorted({(network(r), origin(r)) for r in runs})
    return "Networks: " + "; ".join(f"{net} = {how}" for net, how in played) + "."


# What sets how an adaptation run searched, beyond its model, init and reward: its budget,
# the layers it adapted, its estimator, pairs a step and step rule, and how its noise was
# sized, and its episodes: a run on longer episodes starts lower (more room to gain) and crashes
# more per episode. Not every key (the safeguard's are in the run's config artifact).
ADAPTATION_KEYS = (
    "task.iterations",
    "task.episode_s",
    "task.centre_episodes",
    "task.last_layers",
    "optimizer.estimator",
    "optimizer.population",
    "optimizer.step",
    "optimizer.a",
    "optimizer.noise",
    "task.perturbation",
    "optimizer.scale",
    "task.action_change_pct",
)
# With the noise calibrated to a share of the action range, optimizer.scale is not used.
CALIBRATED = "task.action_change_pct"


def adaptation_setting(run: Run) -> str:
    """`run`'s ADAPTATION_KEYS as overrides (null: not set, as Hydra writes it)."""

    def value(key: str) -> str:
        logged = run.data.params.get(key, "None")  # None is logged as the string "None"
        return "null" if logged == "None" else logged

    calibrated = value(CALIBRATED) != "null"
    return " ".join(
        f"{key}={value(key)}"
        for key in ADAPTATION_KEYS
        if not (calibrated and key == "optimizer.scale")
    )


def settings_note(labelled: list[tuple[str, Run]]) -> str:
    """A table note saying how the adaptation runs behind `labelled` (label, run) searched:
    one line per setting, with the labels of the runs that share it."""
    by_setting: dict[str, list[str]] = {}
    for label, run in labelled:
        by_setting.setdefault(adaptation_setting(run), []).append(label)
    return (
        "Adapted with: "
        + "; ".join(f"{', '.join(labels)}: `{setting}`" for setting, labels in by_setting.items())
        + "."
    )


# How a search setting's strategy names its successive-halving screen: "random + halving (1
# epochs, keep 0.25)".
HALVING = " + halving ("


def search_setting(run: Run) -> tuple[str, str, str]:
    """(space, parameter budget, strategy) of a search run, its strategy named with its
    successive-halving screen where it had one: the runs of a setting differ in their seed."""
    strategy = tag(run, tag_names.SEARCH_STRATEGY)
    halving = tag(run, tag_names.SEARCH_HALVING)
    return (
        tag(run, tag_names.SEARCH_SPACE),
        run.data.params.get("reward.param_budget", "None"),
        f"{strategy}{HALVING}{halving})" if halving else strategy,
    )


def by_setting_and_seed(runs: list[Run]) -> dict[tuple[str, str, str], dict[int, Run]]:
    """The newest run (runs come newest first) of each seed, by search setting; settings and
    seeds in order."""
    settings: dict[tuple[str, str, str], dict[int, Run]] = {}
    newest = newest_by(runs, lambda r: (search_setting(r), int(r.data.params.get("seed", "0"))))
    for (setting, seed), run in sorted(newest.items()):
        settings.setdefault(setting, {})[seed] = run
    return settings


def best_so_far(client: MlflowClient, run: Run, trainings: int | None = None) -> list[float]:
    """A search run's best reward after each of its first `trainings` child trainings (None:
    up to its last), from its whole resume chain's history; a training the history lacks
    carries the best before it, and before its first the best is NaN."""
    steps, values = metric_history(client, run, "search/training_best_reward")
    logged = dict(zip(steps, values, strict=True))
    best, curve = float("nan"), []
    for n in range(1, (max(steps, default=0) if trainings is None else trainings) + 1):
        best = logged.get(n, best)
        curve.append(best)
    return curve


def best_within_child_epochs(client: MlflowClient, run: Run, epochs: int) -> float:
    """A search run's best reward among the children it used while its children's epochs
    added up to at most `epochs`; NaN where none fits, or the run logged no child epochs (a
    run from before they were counted)."""
    steps, spent = metric_history(client, run, "search/training_child_epochs")
    best_steps, best = metric_history(client, run, "search/training_best_reward")
    within = {step for step, total in zip(steps, spent, strict=True) if total <= epochs}
    values = [value for step, value in zip(best_steps, best, strict=True) if step in within]
    return values[-1] if values else float("nan")


def search_runs(client: MlflowClient, scope: Scope) -> list[Run]:
    """The searches proper (and random baselines) at `scope`'s preset, of every seed: not the
    noise ablation's."""
    return [
        r
        for r in finished_runs(client, "search", Scope(scope.preset))
        if tag(r, tag_names.STUDY) != tag_names.NOISE_ABLATION_STUDY
    ]
