"""The paper's Tables 2-5 (and the search comparison) from MLflow runs, ours beside theirs."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from mlflow.entities import Run
from mlflow.tracking import MlflowClient

from gfpas.report.runs import (
    HALVING,
    Scope,
    best_so_far,
    best_within_child_epochs,
    by_setting_and_seed,
    finished_runs,
    metric_history,
    network,
    networks_note,
    newest_by,
    of_trained_models,
    origin,
    search_runs,
    settings_note,
    tag,
)
from gfpas.report.table import Table, fmt
from gfpas.tracking import tags as tag_names

FOUR_CASES = (("bojarski", "random"), ("bojarski", "demo"), ("large", "random"), ("large", "demo"))
SETTINGS = ("S", "S+T", "T")
_SETTING_KEYS = {"S": "demo_S_reward_S", "S+T": "demo_S_reward_ST", "T": "demo_S_reward_T"}


def _short(run: Run) -> str:
    return f"`{run.info.run_id[:8]}`"


def bc_runs(client: MlflowClient, scope: Scope) -> dict:
    """The newest task=bc run of each network."""
    return newest_by(finished_runs(client, "bc", scope), network)


def runs_of_trained_models(client: MlflowClient, task: str, scope: Scope, extra: str) -> list[Run]:
    """finished_runs of `task` whose model is the one Table 2's BC run of its network trained."""
    return of_trained_models(finished_runs(client, task, scope, extra), bc_runs(client, scope))


def bc_evaluations(client: MlflowClient, scope: Scope) -> dict:
    """The newest task=evaluate run of each (model, domain) that drove a BC checkpoint."""
    return newest_by(
        runs_of_trained_models(
            client, "evaluate", scope, f"tags.`{tag_names.POLICY_SOURCE}` = 'bc'"
        ),
        lambda r: (network(r), tag(r, tag_names.DOMAIN)),
    )


def table2(client: MlflowClient, scope: Scope, paper: dict) -> Table:
    runs = bc_runs(client, scope)
    driven = bc_evaluations(client, scope)
    reference = paper.get("bc_results", {})
    table = Table(
        "Table 2 — behavioural cloning: total MSE (steering + throttle + brake)",
        [
            "model",
            "params",
            "train",
            "val",
            "test (target)",
            "source: episodes",
            "crash-free %",
            "reward %",
            "target: episodes",
            "crash-free %",
            "reward %",
            "paper params",
            "paper train",
            "paper val",
            "paper test",
            "config",
            "run",
        ],
        notes=[
            "Ours: highway-env demonstrations, train/val in the source conditions, test in the "
            "held-out target conditions; the paper's: GTA V, 2,267,662 frames. Source / target: "
            "closed-loop episodes driven by the network (task=evaluate, seeded): crash-free % "
            "of episodes and mean reward % (2 a step over the time limit = 100)."
        ],
    )
    for model in sorted(runs, key=lambda m: (m not in reference, m)):
        m, p = runs[model].data.metrics, reference.get(model, {})
        # Per epoch, so a run that resumed a finished training logged none: its resume chain.
        _, train = metric_history(client, runs[model], "bc/train_total_mse")
        table.rows.append(
            [
                model,
                fmt(m.get("bc/params"), ",.0f"),
                fmt(train[-1] if train else None),
                fmt(m.get("bc/val_total_mse_min")),
                fmt(m.get("bc/test_total_mse")),
                *_driving_cells(driven.get((model, "source"))),
                *_driving_cells(driven.get((model, "target"))),
                fmt(p.get("params"), ","),
                fmt(p.get("train"), ".3f"),
                fmt(p.get("val"), ".3f"),
                fmt(p.get("test"), ".3f"),
                origin(runs[model]),
                _short(runs[model]),
            ]
        )
    return table


def _driving_cells(run: Run | None) -> list[str]:
    if run is None:
        return ["–", "–", "–"]
    m = run.data.metrics
    return [
        fmt(m.get("evaluate/episodes"), ".0f"),
        fmt(m.get("evaluate/crash_free_pct"), ".0f"),
        fmt(m.get("evaluate/reward_pct"), ".1f"),
    ]


def best_architecture(client: MlflowClient, run: Run) -> str:
    """The best trained child of a search run, from the trainings it logged."""
    path = client.download_artifacts(run.info.run_id, "search/trainings.json")
    trainings = json.loads(Path(path).read_text())
    # A child a successive-halving screen did not promote was never trained in full.
    trained = [t for t in trainings if t["status"] == "trained"]
    return max(trained, key=lambda t: t["reward"])["arch"] if trained else "–"


def spread(values: list[float], spec: str = ".5f") -> str:
    """Mean ± sample standard deviation of `values` (over seeds); the value alone for one, –
    for none."""
    if not values:
        return "–"
    if len(values) == 1:
        return fmt(values[0], spec)
    return f"{np.mean(values):{spec}} ± {np.std(values, ddof=1):{spec}}"


def search_table(client: MlflowClient, scope: Scope) -> Table:
    """Per search setting (space, budget, strategy): the best reward over its seeds, at the end
    and after N trainings (N the fewest any run of the space and budget used), the child-epochs
    its runs used, and its best seed's child; a note per space says which strategy is ahead
    after N, on how many seeds, and another the same at the fewest child-epochs any run used
    (where every run logged them)."""
    table = Table(
        "Architecture search vs random search at an equal budget of child trainings",
        [
            "space",
            "budget (params)",
            "strategy",
            "seeds",
            "best reward",
            "best after N",
            "trainings used",
            "child-epochs used",
            "best seed's R1 (−val loss)",
            "its params",
            "its architecture",
            "runs",
        ],
        notes=[
            "Over seeds: mean ± sample standard deviation (a seed sets the search's draws and "
            "its children's training). N = the fewest trainings any run of the space and budget "
            "used: the best reward each had found after N distinct children. Child-epochs: the "
            "epochs of all the children a run used (they differ between runs of equal trainings "
            "where a child's epochs grow with its depth, task.child.epochs_per_layer). A "
            "strategy + halving screened every child it used a few epochs and trained in full "
            "only those its screen promoted (task.halving): its trainings are children seen, "
            "so it compares fairly within E child-epochs, against the same strategy without a "
            "screen."
        ],
    )
    spaces: dict[tuple[str, str], dict[str, dict[int, Run]]] = {}
    for (space, budget, strategy), seeds in by_setting_and_seed(search_runs(client, scope)).items():
        spaces.setdefault((space, budget), {})[strategy] = seeds
    for (space, budget), strategies in spaces.items():
        runs = [run for seeds in strategies.values() for run in seeds.values()]
        n = min(int(r.data.metrics.get("search/final_child_trainings", 0)) for r in runs)
        spent = [r.data.metrics.get("search/final_child_epochs") for r in runs]
        epochs = None if None in spent else int(min(spent))
        after_n: dict[str, dict[int, float]] = {}
        within_epochs: dict[str, dict[int, float]] = {}
        for strategy, seeds in strategies.items():
            after_n[strategy] = {
                seed: curve[-1]
                for seed, run in seeds.items()
                if (curve := best_so_far(client, run, n)) and not math.isnan(curve[-1])
            }
            if epochs is not None:
                within_epochs[strategy] = {
                    seed: value
                    for seed, run in seeds.items()
                    if not math.isnan(value := best_within_child_epochs(client, run, epochs))
                }
            finished = [r for r in seeds.values() if "search/final_best_reward" in r.data.metrics]
            best = max(
                finished, key=lambda r: r.data.metrics["search/final_best_reward"], default=None
            )
            used = sorted(
                {int(r.data.metrics.get("search/final_child_trainings", 0)) for r in seeds.values()}
            )
            table.rows.append(
                [
                    space,
                    budget,
                    strategy,
                    str(len(seeds)),
                    spread([r.data.metrics["search/final_best_reward"] for r in finished]),
                    spread(list(after_n[strategy].values())),
                    str(used[0]) if len(used) == 1 else f"{used[0]}–{used[-1]}",
                    spread(
                        [
                            r.data.metrics["search/final_child_epochs"]
                            for r in seeds.values()
                            if "search/final_child_epochs" in r.data.metrics
                        ],
                        ".0f",
                    ),
                    fmt(best and best.data.metrics.get("search/final_best_r1"), ".5f"),
                    fmt(best and best.data.metrics.get("search/final_best_params"), ",.0f"),
                    f"`{best_architecture(client, best)}`" if best else "–",
                    " ".join(_short(r) for r in seeds.values()),
                ]
            )
        for label, after in (
            (f"after N = {n} trainings", after_n),
            (f"within E = {epochs} child-epochs (the fewest any run used)", within_epochs),
        ):
            for subject, others in _comparisons(list(strategies)):
                note = _ahead_of_others(space, budget, label, after, subject, others)
                if note is not None:
                    table.notes.append(note)
    return table


def _ahead_of_others(
    space: str,
    budget: str,
    label: str,
    best: dict[str, dict[int, float]],
    subject: str,
    others: list[str],
) -> str | None:
    """Whether strategy `subject` is ahead of each of `others` at the point `label` names
    (their best rewards there: `best`, by strategy and seed), on the means over seeds and seed
    by seed where both ran a seed; None where there is nothing to compare."""
    mine = best.get(subject, {})
    parts = []
    for strategy in others:
        other = best.get(strategy, {})
        if not other or not mine:
            continue
        shared = sorted(mine.keys() & other.keys())
        ahead = sum(mine[seed] > other[seed] for seed in shared)
        gap = np.mean(list(mine.values())) - np.mean(list(other.values()))
        # Equal means: both found the same children's rewards (a screen that promoted them).
        if gap == 0:
            standing = f"level with {strategy}"
        else:
            standing = f"{'ahead of' if gap > 0 else 'behind'} {strategy} by {abs(gap):.5f}"
        parts.append(
            f"{standing} on the means (ahead on {ahead} of {len(shared)} seeds, level on "
            f"{sum(mine[seed] == other[seed] for seed in shared)})"
        )
    if not parts:
        return None
    return f"Space {space}, budget {budget}, {label}: {subject} is " + "; ".join(parts) + "."


def _comparisons(strategies: list[str]) -> list[tuple[str, list[str]]]:
    """(subject, the strategies it is compared with) for the notes: es against every other
    strategy without a screen, and each strategy with a successive-halving screen against the
    same strategy without one."""
    plain = sorted(s for s in strategies if HALVING not in s)
    pairs = [("es", [s for s in plain if s != "es"])]
    for strategy in sorted(s for s in strategies if HALVING in s):
        pairs.append((strategy, [strategy.split(HALVING)[0]]))
    return pairs


# The params that make two adaptations' episodes alike: their length and the centre's count.
EPISODE_PARAMS = ("task.episode_s", "task.centre_episodes")


def four_case_runs(client: MlflowClient, scope: Scope) -> dict:
    """The newest demonstration-initialised run of each network, and the newest random one on
    the same episodes: a case on 40-s episodes crashes more per episode than one on 20-s
    episodes, so the two cases of a network are compared on alike episodes or not at all."""
    runs = runs_of_trained_models(client, "adapt", scope, f"tags.`{tag_names.REWARD_ON}` = 'T'")
    chosen = newest_by(runs, lambda r: (network(r), tag(r, tag_names.INIT)))

    def episodes(run: Run) -> tuple:
        return tuple(run.data.params.get(key) for key in EPISODE_PARAMS)

    for (net, init), demo in list(chosen.items()):
        if init != "demo":
            continue
        alike = [
            r
            for r in runs
            if network(r) == net
            and tag(r, tag_names.INIT) == "random"
            and episodes(r) == episodes(demo)
        ]
        if alike:
            chosen[(net, "random")] = alike[0]
        else:
            chosen.pop((net, "random"), None)
    return chosen


def table3(client: MlflowClient, scope: Scope, paper: dict) -> Table:
    runs = four_case_runs(client, scope)
    reference = paper.get("four_case", {})
    table = Table(
        "Table 3 — adaptation in the target domain until convergence",
        [
            "case",
            "converged",
            "iterations",
            "episodes",
            "env steps",
            "driving h",
            "wall-clock min",
            "crashes",
            "crashes / episode",
            "lane violations",
            "centre reward % start → end",
            "centre gain (± s.e.)",
            "steps taken back",
            "paper wall-clock h",
            "paper crashes",
            "paper lane violations",
            "run",
        ],
        notes=[
            "Converged: the centre policy (the current iterate, driven on fixed seeded "
            "episodes at every iteration) reached the convergence level; counts are until "
            "then, or the whole run's totals prefixed by ≥ when it did not converge within its "
            "budget. Every episode counts, the centre's and every perturbed policy's. "
            "Crashes / episode is over the whole run. Centre gain: end minus start on the "
            "same fixed episodes, ± the standard error of the episode-by-episode differences "
            "(one centre episode, or a run from before 2026-12-25 or resumed from one: the "
            "difference alone). The end reward is the kept centre's: "
            "a step after which the centre drove worse was taken back (task.safeguard, "
            "by default against the centre kept before it, both on the same fresh episodes; "
            "steps taken back: how often). Paper: GTA V, hours of play."
        ],
    )
    others = sorted(set(runs) - set(FOUR_CASES))
    cases = [c for c in FOUR_CASES if c in runs] + others
    # The paper's case numbers, also where a store holds only some of the cases.
    numbers = {case: n for n, case in enumerate([*FOUR_CASES, *others], 1)}
    for model, init in cases:
        number = numbers[(model, init)]
        run = runs[(model, init)]
        m = run.data.metrics
        converged = m.get("adapt/converged") == 1.0
        prefix, key = ("", "adapt/until_convergence_") if converged else ("≥ ", "adapt/total_")
        steps_key = "steps" if converged else "env_steps"
        p = reference.get(f"{model}_{init}", {})
        wall = m.get(f"{key}wall_time_s")
        drive = m.get(f"{key}driving_time_s")
        table.rows.append(
            [
                f"({number}) {model}, {'w.' if init == 'demo' else 'w.o.'} demo",
                "yes" if converged else "no",
                prefix + fmt(_iterations(m, converged), ".0f"),
                prefix + fmt(m.get(f"{key}episodes"), ",.0f"),
                prefix + fmt(m.get(f"{key}{steps_key}"), ",.0f"),
                prefix + fmt(drive / 3600 if drive is not None else None, ".3f"),
                prefix + fmt(wall / 60 if wall is not None else None, ".1f"),
                prefix + fmt(m.get(f"{key}crashes"), ",.0f"),
                fmt(crashes_per_episode(m), ".3f"),
                prefix + fmt(m.get(f"{key}lane_violations"), ",.0f"),
                f"{fmt(m.get('adapt/initial_centre_reward_pct'), '.1f')} → "
                f"{fmt(m.get('adapt/final_centre_reward_pct'), '.1f')}",
                gain_with_error(m, "centre"),
                fmt(m.get("adapt/total_undone_steps"), ".0f"),
                fmt(p.get("wall_clock_h"), ","),
                fmt(p.get("crashes"), ","),
                fmt(p.get("lane_violations"), ","),
                _short(run),
            ]
        )
    if runs:
        table.notes.append(networks_note(list(runs.values())))
        table.notes.append(settings_note([(f"({numbers[case]})", runs[case]) for case in cases]))
    return table


def gain_with_error(metrics: dict, on: str) -> str:
    """An adaptation's reward gain over its start on the same episodes (`on`: "target", its
    test episodes, or "centre", its fixed ones), ± the standard error of the paired
    differences ("+12.5 ± 6.4"); a run from before the paired gain was logged, or of one
    episode: the difference of the means alone."""
    gain = metrics.get(f"adapt/{on}_reward_gain_pct")
    if gain is None:
        before = metrics.get(f"adapt/initial_{on}_reward_pct")
        after = metrics.get(f"adapt/final_{on}_reward_pct")
        return "–" if before is None or after is None else f"{after - before:+.1f}"
    se = metrics.get(f"adapt/{on}_reward_gain_se_pct", float("nan"))
    return f"{gain:+.1f} ± {se:.1f}" if math.isfinite(se) else f"{gain:+.1f}"


def _iterations(metrics: dict, converged: bool) -> float | None:
    if converged:
        return metrics.get("adapt/until_convergence_iteration")
    evaluations = metrics.get("adapt/centre_iterations")
    return evaluations - 1 if evaluations is not None else None


def crashes_per_episode(metrics: dict) -> float | None:
    crashes, episodes = metrics.get("adapt/total_crashes"), metrics.get("adapt/total_episodes")
    return crashes / episodes if crashes is not None and episodes else None


def _settings_runs(client: MlflowClient, scope: Scope) -> dict:
    return newest_by(
        runs_of_trained_models(client, "adapt", scope, f"tags.`{tag_names.INIT}` = 'demo'"),
        lambda r: (network(r), tag(r, tag_names.REWARD_ON)),
    )


def _reward_settings_note(runs: dict) -> str:
    """How the runs of Tables 4-5 (by model and reward setting) searched."""
    return settings_note(
        [(f"{model} {reward}", run) for (model, reward), run in sorted(runs.items())]
    )


def table4(client: MlflowClient, scope: Scope, paper: dict) -> Table:
    runs = _settings_runs(client, scope)
    reference = paper.get("target_test_loss", {})
    table = Table(
        "Table 4 — total MSE on the target-domain test set: behavioural cloning vs adapted",
        [
            "model",
            "behavioural cloning",
            *(f"demo S, reward {s}" for s in SETTINGS),
            "BC target reward %",
            *(f"reward {s}: target reward %" for s in SETTINGS),
            "BC target km",
            *(f"reward {s}: target km" for s in SETTINGS),
            "paper BC",
            *(f"paper reward {s}" for s in SETTINGS),
        ],
        notes=[
            "Behavioural cloning = the demo-initialised policy before adaptation. The paper "
            "gives the Bojarski model only for reward S+T. Target reward %: closed loop, mean "
            "reward of the policy before (BC) and after adaptation over the target episodes "
            "task=evaluate drives (the seeds and full length of Table 2's target column; not "
            "counted in the lifetime, driven by every setting, also S). Target km: the "
            "distance driven in those episodes; the reward counts steps, not distance, so a "
            "policy that drives slower can score higher."
        ],
    )
    for model in sorted({m for m, _ in runs}):
        first = next(run for (m, _), run in runs.items() if m == model)
        p = reference.get(model, {})
        ours = [runs.get((model, s)) for s in SETTINGS]
        paper_cols = [
            p.get(_SETTING_KEYS[s], p.get("demo_S_reward_TS") if s == "S+T" else None)
            for s in SETTINGS
        ]
        table.rows.append(
            [
                model,
                fmt(first.data.metrics.get("adapt/initial_test_total_mse")),
                *(
                    fmt(r.data.metrics.get("adapt/final_test_total_mse")) if r else "–"
                    for r in ours
                ),
                fmt(_target_metric(first, "initial", "reward_pct"), ".1f"),
                *(fmt(_target_metric(r, "final", "reward_pct"), ".1f") if r else "–" for r in ours),
                fmt(_target_metric(first, "initial", "km"), ".1f"),
                *(fmt(_target_metric(r, "final", "km"), ".1f") if r else "–" for r in ours),
                fmt(p.get("behavioral_cloning"), ".3f"),
                *(fmt(v, ".0e") for v in paper_cols),
            ]
        )
    if runs:
        table.notes.append(networks_note(list(runs.values())))
        table.notes.append(_reward_settings_note(runs))
    return table


def _target_metric(run: Run, when: str, name: str) -> float | None:
    """A closed-loop figure (reward_pct, km) of a run's policy on the target test episodes,
    before or after adaptation."""
    return run.data.metrics.get(f"adapt/{when}_target_{name}")


def table5(client: MlflowClient, scope: Scope, paper: dict) -> Table:
    runs = _settings_runs(client, scope)
    reference = paper.get("complex_scene", {})
    table = Table(
        "Table 5 — predictions on a scene where braking is right",
        [
            "model",
            "output",
            "behavioural cloning",
            *(f"reward {s}" for s in SETTINGS),
            "paper BC",
            *(f"paper reward {s}" for s in SETTINGS),
        ],
        notes=[
            "Ours: a stalled car 18 m ahead in the ego's lane at 25 m/s, target-domain "
            "condition rain_night; the paper's: a pedestrian crossing on a green light."
        ],
    )
    for model in sorted({m for m, _ in runs}):
        first = next(run for (m, _), run in runs.items() if m == model)
        p = reference.get(model, {})
        for label in ("steering", "brake", "throttle"):
            cells = [fmt(first.data.metrics.get(f"adapt/initial_scene_{label}"), ".3f")]
            for s in SETTINGS:
                r = runs.get((model, s))
                cells.append(
                    fmt(r.data.metrics.get(f"adapt/final_scene_{label}"), ".3f") if r else "–"
                )
            paper_cells = [p.get("behavioral_cloning", {}).get(label)] + [
                p.get(f"reward_{s.replace('+', '')}", {}).get(label) for s in SETTINGS
            ]
            table.rows.append([model, label, *cells, *(fmt(v, ".3f") for v in paper_cells)])
    if runs:
        table.notes.append(networks_note(list(runs.values())))
        table.notes.append(_reward_settings_note(runs))
    return table
