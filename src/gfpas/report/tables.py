"""The paper's Tables 2-5 (and the search comparison) from MLflow runs, ours beside theirs."""

from __future__ import annotations

import json
from pathlib import Path

from mlflow.entities import Run
from mlflow.tracking import MlflowClient

from gfpas.report.runs import (
    finished_runs,
    metric_history,
    network,
    networks_note,
    newest_by,
    origin,
    search_runs,
    tag,
)
from gfpas.report.table import Table, fmt
from gfpas.tracking import tags as tag_names

FOUR_CASES = (("bojarski", "random"), ("bojarski", "demo"), ("large", "random"), ("large", "demo"))
SETTINGS = ("S", "S+T", "T")
_SETTING_KEYS = {"S": "demo_S_reward_S", "S+T": "demo_S_reward_ST", "T": "demo_S_reward_T"}


def _short(run: Run) -> str:
    return f"`{run.info.run_id[:8]}`"


def bc_evaluations(client: MlflowClient, preset: str) -> dict:
    """The newest task=evaluate run of each (model, domain) that drove a BC checkpoint."""
    return newest_by(
        finished_runs(client, "evaluate", preset, f"tags.`{tag_names.POLICY_SOURCE}` = 'bc'"),
        lambda r: (network(r), tag(r, tag_names.DOMAIN)),
    )


def bc_runs(client: MlflowClient, preset: str) -> dict:
    """The newest task=bc run of each network."""
    return newest_by(finished_runs(client, "bc", preset), network)


def table2(client: MlflowClient, preset: str, paper: dict) -> Table:
    runs = bc_runs(client, preset)
    driven = bc_evaluations(client, preset)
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
    return max(trainings, key=lambda t: t["reward"])["arch"] if trainings else "–"


def search_table(client: MlflowClient, preset: str) -> Table:
    searches = search_runs(client, preset)
    runs = newest_by(
        searches,
        lambda r: (
            tag(r, tag_names.SEARCH_SPACE),
            tag(r, tag_names.SEARCH_STRATEGY),
            r.data.params.get("reward.param_budget", "None"),
        ),
    )
    table = Table(
        "Architecture search vs random search at an equal budget of child trainings",
        [
            "space",
            "budget (params)",
            "strategy",
            "best reward",
            "its R1 (−val loss)",
            "its params",
            "trainings used",
            "best after N",
            "best architecture",
            "run",
        ],
        notes=[
            "N = the smaller number of trainings either strategy of a pair used: the best "
            "reward each had found after N distinct children."
        ],
    )
    groups: dict[tuple, dict[str, Run]] = {}
    for (space, strategy, budget), run in runs.items():
        groups.setdefault((space, budget), {})[strategy] = run
    for (space, budget), pair in sorted(groups.items()):
        used = {
            s: int(r.data.metrics.get("search/final_child_trainings", 0)) for s, r in pair.items()
        }
        n = min(used.values())
        for strategy, run in sorted(pair.items()):
            m = run.data.metrics
            steps, best = metric_history(client, run, "search/training_best_reward")
            at_n = [value for step, value in zip(steps, best, strict=True) if step <= n]
            table.rows.append(
                [
                    space,
                    budget,
                    strategy,
                    fmt(m.get("search/final_best_reward"), ".5f"),
                    fmt(m.get("search/final_best_r1"), ".5f"),
                    fmt(m.get("search/final_best_params"), ",.0f"),
                    str(used[strategy]),
                    fmt(at_n[-1] if at_n else None, ".5f"),
                    f"`{best_architecture(client, run)}`",
                    _short(run),
                ]
            )
    return table


def four_case_runs(client: MlflowClient, preset: str) -> dict:
    return newest_by(
        finished_runs(client, "adapt", preset, f"tags.`{tag_names.REWARD_ON}` = 'T'"),
        lambda r: (network(r), tag(r, tag_names.INIT)),
    )


def table3(client: MlflowClient, preset: str, paper: dict) -> Table:
    runs = four_case_runs(client, preset)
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
            "Crashes / episode is over the whole run. The end reward is the kept centre's: "
            "a step after which the centre drove worse was taken back (task.safeguard, "
            "by default against the centre kept before it, both on the same fresh episodes; "
            "steps taken back: how often). Paper: GTA V, hours of play."
        ],
    )
    cases = [c for c in FOUR_CASES if c in runs] + sorted(set(runs) - set(FOUR_CASES))
    for number, (model, init) in enumerate(cases, 1):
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
                fmt(m.get("adapt/total_undone_steps"), ".0f"),
                fmt(p.get("wall_clock_h"), ","),
                fmt(p.get("crashes"), ","),
                fmt(p.get("lane_violations"), ","),
                _short(run),
            ]
        )
    if runs:
        table.notes.append(networks_note(list(runs.values())))
    return table


def _iterations(metrics: dict, converged: bool) -> float | None:
    if converged:
        return metrics.get("adapt/until_convergence_iteration")
    evaluations = metrics.get("adapt/centre_iterations")
    return evaluations - 1 if evaluations is not None else None


def crashes_per_episode(metrics: dict) -> float | None:
    crashes, episodes = metrics.get("adapt/total_crashes"), metrics.get("adapt/total_episodes")
    return crashes / episodes if crashes is not None and episodes else None


def _settings_runs(client: MlflowClient, preset: str) -> dict:
    return newest_by(
        finished_runs(client, "adapt", preset, f"tags.`{tag_names.INIT}` = 'demo'"),
        lambda r: (network(r), tag(r, tag_names.REWARD_ON)),
    )


def table4(client: MlflowClient, preset: str, paper: dict) -> Table:
    runs = _settings_runs(client, preset)
    reference = paper.get("target_test_loss", {})
    table = Table(
        "Table 4 — total MSE on the target-domain test set: behavioural cloning vs adapted",
        [
            "model",
            "behavioural cloning",
            *(f"demo S, reward {s}" for s in SETTINGS),
            "BC target reward %",
            *(f"reward {s}: target reward %" for s in SETTINGS),
            "paper BC",
            *(f"paper reward {s}" for s in SETTINGS),
        ],
        notes=[
            "Behavioural cloning = the demo-initialised policy before adaptation. The paper "
            "gives the Bojarski model only for reward S+T. Target reward %: closed loop, mean "
            "reward of the policy before (BC) and after adaptation over the same seeded "
            "target-domain test episodes (not counted in the lifetime, driven by every "
            "setting, also S)."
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
                fmt(_target_reward(first, "initial"), ".1f"),
                *(fmt(_target_reward(r, "final"), ".1f") if r else "–" for r in ours),
                fmt(p.get("behavioral_cloning"), ".3f"),
                *(fmt(v, ".0e") for v in paper_cols),
            ]
        )
    if runs:
        table.notes.append(networks_note(list(runs.values())))
    return table


def _target_reward(run: Run, when: str) -> float | None:
    """Closed-loop target reward % of a run's policy before or after adaptation."""
    return run.data.metrics.get(f"adapt/{when}_target_reward_pct")


def table5(client: MlflowClient, preset: str, paper: dict) -> Table:
    runs = _settings_runs(client, preset)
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
    return table
