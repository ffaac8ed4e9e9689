"""The paper's claims, each checked against this store's runs: supported, not supported, or
not measured (or, holding for the models measured, not measured for the others), with the
numbers that decide it. Nothing here is typed in: every figure comes from a run, and a claim
whose runs are missing says so."""

from __future__ import annotations

from dataclasses import dataclass

from mlflow.tracking import MlflowClient

from gfpas.report.runs import Scope, metric_history, origin
from gfpas.report.table import fmt
from gfpas.report.tables import (
    FOUR_CASES,
    SETTINGS,
    _settings_runs,
    bc_evaluations,
    bc_runs,
    crashes_per_episode,
    four_case_runs,
    gain_with_error,
)

# The bars this project set itself (issue "The study learns"), not the paper's figures.
BC_CRASH_FREE_PCT = 90.0
BC_REWARD_PCT = 90.0
BC_MIN_EPISODES = 50
ADAPT_GAIN_POINTS = 10.0
DEMO_CRASH_RATIO = 1 / 3
SCENE_BRAKE = 0.5
LOWER_LOSS = (
    "the small and large networks (the paper's: the searched ones) have lower test (target) loss "
    "than Bojarski's"
)
# Fig. 3b plots reward against controller iterations: with fewer, the two noises have drawn a
# few populations and the estimator (es or spsa) has hardly acted (at 1 iteration both estimators
# find the same best child), so no difference between the noises can show.
ABLATION_MIN_ITERATIONS = 10
LAPLACE = (
    "Laplace noise reaches slightly higher reward than Gaussian (the paper also says it is less "
    "noisy; one run per setting cannot test that)"
)


@dataclass
class Claim:
    source: str  # where the paper makes it
    statement: str
    verdict: str  # "supported", "not supported", "not measured" (for some models: "... for m")
    evidence: str

    def markdown(self) -> str:
        return f"- **{self.source}: {self.statement}** — *{self.verdict}*. {self.evidence}"


def _verdict(ok: bool | None, unmeasured: list[str] | None = None) -> str:
    """The verdict of a claim over several models: `ok` over those measured, `unmeasured` the
    models the claim needs that have no runs (a claim of both models is not supported by one)."""
    if ok is None:
        return "not measured"
    if not ok:
        return "not supported"
    return f"not measured for {', '.join(unmeasured)}" if unmeasured else "supported"


def _unmeasured_part(names: list[str], why: str = "no finished run") -> list[str]:
    return [f"{name}: {why}" for name in names]


# The models of the four-case study (Table 3), and the network of Tables 4-5's settings.
FOUR_CASE_MODELS = sorted({model for model, _ in FOUR_CASES})
SETTINGS_MODEL = "large"


def _unmeasured_settings(runs: dict, *metrics: str) -> list[str]:
    """Tables 4-5's settings of SETTINGS_MODEL whose run (in `runs`, by model and setting) is
    missing or did not log every one of `metrics`."""
    lacking = []
    for setting in SETTINGS:
        run = runs.get((SETTINGS_MODEL, setting))
        if run is None or any(run.data.metrics.get(name) is None for name in metrics):
            lacking.append(f"{SETTINGS_MODEL} {setting}")
    return lacking


def bc_drives(client: MlflowClient, scope: Scope) -> Claim:
    driven = bc_evaluations(client, scope)
    source = {m: r.data.metrics for (m, d), r in driven.items() if d == "source"}
    undriven = sorted(set(bc_runs(client, scope)) - set(source))
    parts, ok = [], None
    for model, m in sorted(source.items()):
        episodes = m.get("evaluate/episodes", 0)
        passed = (
            episodes >= BC_MIN_EPISODES
            and m.get("evaluate/crash_free_pct", 0) >= BC_CRASH_FREE_PCT
            and m.get("evaluate/reward_pct", 0) >= BC_REWARD_PCT
        )
        ok = passed if ok is None else ok and passed
        parts.append(
            f"{model}: {m.get('evaluate/crash_free_pct', float('nan')):.0f} % crash-free, "
            f"{m.get('evaluate/reward_pct', float('nan')):.1f} % reward over {episodes:.0f} "
            "source episodes"
        )
    return Claim(
        "Sec. 4.1 / Table 2",
        f"behavioural cloning yields policies that drive (our bar: ≥ {BC_CRASH_FREE_PCT:.0f} % "
        f"crash-free and ≥ {BC_REWARD_PCT:.0f} % reward over ≥ {BC_MIN_EPISODES} source "
        "episodes, each model)",
        _verdict(ok, undriven),
        "; ".join(parts + _unmeasured_part(undriven, "not driven in the source"))
        or "no task=evaluate runs of the BC policies in this store.",
    )


def searched_nets_lower_loss(client: MlflowClient, scope: Scope) -> Claim:
    runs = bc_runs(client, scope)
    test = {m: r.data.metrics.get("bc/test_total_mse") for m, r in runs.items()}
    if test.get("bojarski") is None or not any(test.get(m) for m in ("small", "large")):
        return Claim("Table 2", LOWER_LOSS, "not measured", "the BC runs are missing.")
    others = {m: v for m, v in test.items() if m in ("small", "large") and v is not None}
    untrained = sorted({"small", "large"} - set(others))
    ok = all(v < test["bojarski"] for v in others.values())
    # Which config each network was: the searches' exports, or the shipped stand-ins.
    figures = [f"{m} {v:.4f} ({origin(runs[m])})" for m, v in sorted(others.items())]
    return Claim(
        "Table 2",
        LOWER_LOSS,
        _verdict(ok, untrained),
        f"test total MSE: bojarski {test['bojarski']:.4f}, "
        + ", ".join(figures + _unmeasured_part(untrained, "no BC run"))
        + ".",
    )


def _four_case_metrics(client: MlflowClient, scope: Scope) -> dict:
    return {key: run.data.metrics for key, run in four_case_runs(client, scope).items()}


def demo_adapts(client: MlflowClient, scope: Scope) -> Claim:
    runs = _four_case_metrics(client, scope)
    demo = {model: m for (model, init), m in runs.items() if init == "demo"}
    parts, ok, unmeasured = [], None, []
    for model in FOUR_CASE_MODELS:
        m = demo.get(model, {})
        start = m.get("adapt/initial_centre_reward_pct")
        end = m.get("adapt/final_centre_reward_pct")
        if start is None or end is None:
            unmeasured.append(model)
            continue
        converged = m.get("adapt/converged") == 1.0
        passed = converged and end - start >= ADAPT_GAIN_POINTS
        ok = passed if ok is None else ok and passed
        tested = (
            m.get("adapt/initial_target_reward_pct"),
            m.get("adapt/final_target_reward_pct"),
        )
        parts.append(
            f"{model}: centre target reward {start:.1f} → {end:.1f} % "
            f"({paired_gain_text(m, 'centre')}), {'converged' if converged else 'not converged'} "
            f"after {m.get('adapt/centre_iterations', 0) - 1:.0f} iterations, "
            f"{m.get('adapt/total_undone_steps', 0):.0f} steps taken back; target test "
            f"episodes {fmt(tested[0], '.1f')} → {fmt(tested[1], '.1f')} %"
        )
    return Claim(
        "Sec. 4.3 / Table 3",
        "a demonstration-initialised policy adapts to the target domain and converges (our "
        f"bar: the centre's target reward rises ≥ {ADAPT_GAIN_POINTS:.0f} points and reaches "
        "the convergence level (shown: the gain ± its standard error over the centre's fixed "
        "episodes, paired episode by episode); the centre's episodes also decide when it has "
        "converged, so the target test episodes of Table 4, which decide nothing, are the "
        "unselected check)",
        _verdict(ok, unmeasured),
        "; ".join(parts + _unmeasured_part(unmeasured))
        or "no four-case runs with demonstrations in this store.",
    )


def demo_crashes_less(client: MlflowClient, scope: Scope) -> Claim:
    runs = _four_case_metrics(client, scope)
    parts, ok, unmeasured = [], None, []
    for model in FOUR_CASE_MODELS:
        with_demo = crashes_per_episode(runs.get((model, "demo"), {}))
        without = crashes_per_episode(runs.get((model, "random"), {}))
        if with_demo is None or without is None:
            unmeasured.append(model)
            continue
        passed = with_demo <= DEMO_CRASH_RATIO * without
        ok = passed if ok is None else ok and passed
        ratio = f"ratio {with_demo / without:.2f}" if without else "none without"
        parts.append(
            f"{model}: {with_demo:.3f} crashes/episode with demonstrations, {without:.3f} "
            f"without ({ratio})"
        )
    return Claim(
        "Table 3",
        "starting from demonstrations crashes far less on the way (our bar: crashes per "
        f"episode with demonstrations ≤ {DEMO_CRASH_RATIO:.2f} of those without, both models; "
        "the paper's ratios of crash counts are 0.09 and 0.12)",
        _verdict(ok, unmeasured),
        "; ".join(parts + _unmeasured_part(unmeasured, "no finished run of each case"))
        or "the four-case runs are missing.",
    )


def paired_gain_text(metrics: dict, on: str = "target") -> str:
    """The adapted policy's gain over its start on the same episodes (`on`: the target test
    episodes, or the centre's fixed ones), as text: ± its error and the episodes driven
    better / worse where the run logged them."""
    gain = gain_with_error(metrics, on)
    text = gain if gain == "–" else f"{gain} points"
    if f"adapt/{on}_episodes_better" not in metrics:
        return text
    return (
        f"{text}, {metrics[f'adapt/{on}_episodes_better']:.0f} episodes better / "
        f"{metrics.get(f'adapt/{on}_episodes_worse', 0):.0f} worse"
    )


def adapted_drives_better(client: MlflowClient, scope: Scope) -> tuple[Claim, Claim]:
    runs = _settings_runs(client, scope)
    closed, mse = [], []
    closed_ok = mse_ok = None
    closed_missing = _unmeasured_settings(
        runs, "adapt/initial_target_reward_pct", "adapt/final_target_reward_pct"
    )
    mse_missing = _unmeasured_settings(
        runs, "adapt/initial_test_total_mse", "adapt/final_test_total_mse"
    )
    for (model, setting), run in sorted(runs.items()):
        if setting not in SETTINGS:
            continue
        m = run.data.metrics
        before, after = (
            m.get("adapt/initial_target_reward_pct"),
            m.get("adapt/final_target_reward_pct"),
        )
        if before is not None and after is not None:
            closed_ok = (after >= before) if closed_ok is None else closed_ok and after >= before
            km = m.get("adapt/initial_target_km"), m.get("adapt/final_target_km")
            distance = f", {km[0]:.1f} → {km[1]:.1f} km" if None not in km else ""
            closed.append(
                f"{model} {setting}: {before:.1f} → {after:.1f} % ({paired_gain_text(m)}{distance})"
            )
        l0, l1 = m.get("adapt/initial_test_total_mse"), m.get("adapt/final_test_total_mse")
        if l0 is not None and l1 is not None:
            mse_ok = (l1 < l0) if mse_ok is None else mse_ok and l1 < l0
            mse.append(f"{model} {setting}: {l0:.4f} → {l1:.4f}")
    return (
        Claim(
            "Table 4 (closed loop)",
            "the adapted policies drive the target at least as well as behavioural cloning",
            _verdict(closed_ok, closed_missing),
            "target reward % over the target episodes task=evaluate drives (Table 2's target "
            "column: the same seeds and length), the BC policy and the adapted one each "
            "driving every episode (the gain per episode, its mean ± standard error, and the "
            "episodes driven better / worse; the distance driven in them): "
            + ("; ".join(closed + _unmeasured_part(closed_missing)) + "." if closed else "no runs.")
            + " The reward counts steps, not distance: a gain that comes with fewer km is "
            "partly slower driving.",
        ),
        Claim(
            "Table 4",
            "adaptation lowers the target-domain test loss (the paper: from 0.19-0.21 to "
            "1e-5 to 1e-4)",
            _verdict(mse_ok, mse_missing),
            "target test total MSE, BC → adapted: "
            + ("; ".join(mse + _unmeasured_part(mse_missing)) + "." if mse else "no runs.")
            + " The driving reward does not pull toward the demonstrator's labels, so a "
            "policy can drive better and imitate worse.",
        ),
    )


def adapted_brakes(client: MlflowClient, scope: Scope) -> Claim:
    runs = _settings_runs(client, scope)
    missing = _unmeasured_settings(runs, "adapt/initial_scene_brake", "adapt/final_scene_brake")
    parts, ok = [], None
    for (model, setting), run in sorted(runs.items()):
        m = run.data.metrics
        before, after = m.get("adapt/initial_scene_brake"), m.get("adapt/final_scene_brake")
        if before is None or after is None:
            continue
        passed = after >= SCENE_BRAKE
        ok = passed if ok is None else ok and passed
        parts.append(f"{model} {setting}: brake {before:.3f} → {after:.3f}")
    return Claim(
        "Table 5",
        "after adaptation the policy brakes where braking is right (our bar: brake ≥ "
        f"{SCENE_BRAKE} on the stalled-car scene; the paper: 0.18-0.19 → 0.57-0.96)",
        _verdict(ok, missing),
        "; ".join(parts + _unmeasured_part(missing)) or "no reward-setting runs.",
    )


def laplace_less_noisy(client: MlflowClient, scope: Scope) -> Claim:
    """Laplace against Gaussian setting by setting: the two runs of each estimator and scale
    (the grid the paper searched) compared with each other, not pooled means alone. Runs too
    short for the noise to have steered the controller measure nothing."""
    from gfpas.report.figures import noise_ablation_runs

    runs = {
        key: run
        for key, run in noise_ablation_runs(client, scope).items()
        if "search/final_best_reward" in run.data.metrics
    }
    # Over the resume chain: a run killed and resumed holds only the iterations after it.
    iterations = {
        key: len(metric_history(client, run, "search_iteration/reward")[0])
        for key, run in runs.items()
    }
    most = max(iterations.values(), default=0)
    if runs and most < ABLATION_MIN_ITERATIONS:
        return Claim(
            "Fig. 3b",
            LAPLACE,
            "not measured",
            f"the ablation's runs made at most {most} controller iteration"
            f"{'' if most == 1 else 's'} (preset.search_ablation_child_trainings); a "
            f"difference needs {ABLATION_MIN_ITERATIONS}: before that the best child is a draw "
            "of the first populations, which the estimator has not yet shaped.",
        )
    best = {
        key: run.data.metrics["search/final_best_reward"]
        for key, run in runs.items()
        if iterations[key] >= ABLATION_MIN_ITERATIONS
    }
    pairs = {
        key[1:]: (value, best[("gaussian", *key[1:])])
        for key, value in sorted(best.items())
        if key[0] == "laplace" and ("gaussian", *key[1:]) in best
    }
    if not pairs:
        return Claim(
            "Fig. 3b", LAPLACE, "not measured", "no setting has both a laplace and a gaussian run."
        )
    wins = sum(laplace > gaussian for laplace, gaussian in pairs.values())
    mean = [sum(pair[i] for pair in pairs.values()) / len(pairs) for i in (0, 1)]
    each = "; ".join(
        f"{estimator} scale {scale}: {laplace:.4f} vs {gaussian:.4f}"
        for (estimator, scale), (laplace, gaussian) in pairs.items()
    )
    return Claim(
        "Fig. 3b",
        LAPLACE,
        # Higher on average and in most settings: one lucky child must not carry the grid.
        _verdict(mean[0] > mean[1] and 2 * wins > len(pairs)),
        f"best search reward, laplace vs gaussian, in each setting of the grid ({each}): "
        f"laplace higher in {wins} of {len(pairs)}, mean {mean[0]:.4f} vs {mean[1]:.4f}; "
        "one seed each.",
    )


def all_claims(client: MlflowClient, scope: Scope) -> list[Claim]:
    return [
        bc_drives(client, scope),
        searched_nets_lower_loss(client, scope),
        demo_adapts(client, scope),
        demo_crashes_less(client, scope),
        *adapted_drives_better(client, scope),
        adapted_brakes(client, scope),
        laplace_less_noisy(client, scope),
    ]


def markdown(claims: list[Claim], scope: Scope) -> str:
    lines = [
        f"## The paper's claims at {scope}",
        "",
        "Each verdict is computed from the runs in the tables below; the bars are this "
        "project's (highway-env is not GTA V, so the paper's figures are not targets).",
        "",
        *(claim.markdown() for claim in claims),
        "",
    ]
    return "\n".join(lines)
