"""Every metric a gfpas run logs, named in one place and explained (docs/metrics.md is made
from this table: `python -m gfpas.tracking.metrics > docs/metrics.md`)."""

from __future__ import annotations

import re
from collections.abc import Mapping

import mlflow

METRICS: dict[str, str] = {
    # The gradient-free engine, per iteration (step = iteration index, from 0).
    "es/mean_value": "Mean of the 2K measurements y± of the iteration's perturbed candidates.",
    "es/max_value": "Largest of the iteration's 2K measurements y±.",
    "es/best_value": "Largest measurement seen so far in the run (over all perturbed candidates).",
    "es/gradient_norm": "Euclidean norm of the gradient estimate before the update rule.",
    "es/step_size": "Step size of the iteration: the gain a_k times the run's step scale (SGD "
    "step, or Adam's learning rate; adaptation's safeguard shrinks the scale).",
    "es/perturbation_size": "Gain c_k: candidates are θ ± c_k·Δ (task=search with "
    "task.locality: c_k adapted to how many members decode a different child).",
    "es/evaluations": "Objective evaluations so far in the run (2K per iteration).",
    "es/wall_time_s": "Seconds spent in ask, evaluation and tell so far, summed across resumes.",
    # task=es_bench, per iteration.
    "es_bench/center_value": "Noise-free objective at the current iterate θ (a reward: −f(θ)).",
    # task=es_bench, once at the end.
    "es_bench/final_value": "Noise-free objective at the final iterate.",
    "es_bench/initial_value": "Noise-free objective at the starting point.",
    "es_bench/iterations_per_s": "Iterations per second of wall time over the whole run.",
    # task=collect, once at the end.
    "collect/frames": "Frames in the dataset, all splits (reused shards included).",
    "collect/frames_collected": "Frames collected by this run (shards it did not find on disk).",
    "collect/frames_per_s": "Frames collected per second of wall time by this run, all workers.",
    "collect/shards_reused": "Shards found complete and verified on disk, so not collected again.",
    "collect/expert_episodes": "Source-domain (train + val) episodes the expert drove.",
    "collect/expert_crash_free_pct": "Percent of those episodes that ended without a crash.",
    "collect/expert_lane_violations_per_km": "Lane-violation events per km over those episodes.",
    "collect/expert_km": "Kilometres the expert drove in those episodes.",
    # task=expert_eval, once at the end.
    "expert_eval/episodes": "Episodes the expert drove in `domain`.",
    "expert_eval/crash_free_pct": "Percent of episodes without a crash (collision or off-road).",
    "expert_eval/crashes": "Crashes: collisions plus off-road exits.",
    "expert_eval/lane_violations": "Lane-violation events (counted once at each onset).",
    "expert_eval/lane_violations_per_km": "Lane-violation events per km driven.",
    "expert_eval/km": "Kilometres driven.",
    "expert_eval/meets_bar": "1 if crash-free % and violations/km meet the task's bar, else 0.",
    # task=bc, once at the end.
    "bc/params": "Parameters of the trained network.",
    "bc/r1": "R1 = −(minimum validation total MSE over the last 5 epochs), the search's reward.",
    "bc/val_total_mse_min": "Lowest validation total MSE over all epochs.",
    "bc/eval_episodes": "Closed-loop episodes driven by the trained network in `domain`.",
    "bc/eval_crash_free_pct": "Percent of those episodes that ended without a crash.",
    "bc/eval_crashes": "Crashes (collisions plus off-road exits) in those episodes.",
    "bc/eval_crashes_per_km": "Crashes per km driven in those episodes.",
    "bc/eval_lane_violations_per_km": "Lane-violation events per km in those episodes.",
    "bc/eval_km": "Kilometres the network drove in those episodes.",
    "bc/eval_reward_pct": "Mean episode reward in % of the maximum (2 a step over the time limit).",
    # task=evaluate, once at the end: a policy's seeded episodes in `domain` (bc's eval seeds).
    "evaluate/episodes": "Episodes the evaluated policy drove in `domain`.",
    "evaluate/crash_free_pct": "Percent of those episodes that ended without a crash.",
    "evaluate/crashes": "Crashes (collisions plus off-road exits) in those episodes.",
    "evaluate/crashes_per_km": "Crashes per km driven.",
    "evaluate/lane_violations": "Lane-violation events (counted once at each onset).",
    "evaluate/lane_violations_per_km": "Lane-violation events per km driven.",
    "evaluate/km": "Kilometres the policy drove in those episodes.",
    "evaluate/reward_pct": "Mean episode reward in % of the maximum (2 a step over the time "
    "limit).",
    "evaluate/reward_pct_std": "Standard deviation of the episode reward % across the episodes.",
    # The same episodes grouped by road, and by condition (a name per group: <road> is e.g.
    # rural, <condition> e.g. fog_day); episodes.csv has every episode.
    "evaluate/by_road/<road>/episodes": "Episodes driven on that road.",
    "evaluate/by_road/<road>/crash_free_pct": "Percent of them without a crash.",
    "evaluate/by_road/<road>/reward_pct": "Their mean episode reward in % of the maximum.",
    "evaluate/by_road/<road>/collisions": "Their crashes that were collisions.",
    "evaluate/by_road/<road>/off_road": "Their crashes that were exits off the road.",
    "evaluate/by_condition/<condition>/episodes": "Episodes driven in that weather and light.",
    "evaluate/by_condition/<condition>/crash_free_pct": "Percent of them without a crash.",
    "evaluate/by_condition/<condition>/reward_pct": "Their mean episode reward in % of the "
    "maximum.",
    "evaluate/by_condition/<condition>/collisions": "Their crashes that were collisions.",
    "evaluate/by_condition/<condition>/off_road": "Their crashes that were exits off the road.",
    # task=search, per iteration (es: controller iteration; random: one draw per step).
    "search_iteration/reward": "Reward R of the child the controller's current weights decode "
    "(es, greedy) or of the child drawn (random); penalised children get their recorded "
    "penalty.",
    "search_iteration/r1": "R1 = −(min validation total MSE over the child's last 5 epochs) of "
    "that child.",
    "search_iteration/r2": "R2, the parameter count of that child.",
    "search_iteration/depth": "Layers of that child (es: the depth being optimised).",
    "search_iteration/best_reward": "Best reward of any trained child so far in the run.",
    "search_iteration/child_trainings": "Distinct children the run has used so far (trained now "
    "or found in the shared cache): what the budget counts.",
    "search_iteration/cache_hits": "Evaluations answered from the child cache (no training).",
    # task=search, per child training (step = number of distinct children used so far).
    "search/training_reward": "Reward of the child that used this training.",
    "search/training_best_reward": "Best reward so far, against child trainings used.",
    "search/training_child_epochs": "Epochs of the run's children so far, this one's included "
    "(a child's epochs grow with its depth where task.child.epochs_per_layer > 0; with a "
    "successive-halving screen, a child counts its screen's epochs, and its full training's "
    "if promoted).",
    # task=search, once at the end.
    "search/final_best_reward": "Reward of the best child of the run.",
    "search/final_best_r1": "R1 of the best child.",
    "search/final_best_params": "Parameters of the best child.",
    "search/final_child_trainings": "Child trainings the run used in all.",
    "search/final_child_epochs": "Epochs of all the children the run used.",
    "search/final_full_trainings": (
        "Children the run trained in full: all it used, less those a successive-halving "
        "screen (task.halving) did not promote."
    ),
    # task=adapt, per iteration (step = iteration). Lifetime counters count every episode of
    # every perturbed policy since the run began, across resumes.
    "adapt/centre_reward_pct": "Mean reward % of the centre policy (the iterate before this "
    "iteration's update; step 0 is the starting policy) on its fixed episodes: the adaptation "
    "curve and the convergence test.",
    "adapt/centre_crashes": "Crashes of the centre policy's episodes over the lifetime so far "
    "(its fixed episodes and, with the paired safeguard, the fresh ones).",
    "adapt/kept_centre_reward_pct": "Centre reward % of the centre kept after this drive: the "
    "driven one, or where the safeguard took the step back, the one kept before it.",
    "adapt/undone_steps": "Steps the safeguard has taken back so far (task.safeguard).",
    "adapt/paired_margin_pct": "With task.safeguard.compare=paired: the centre's reward % "
    "minus the centre kept before it, both on this iteration's fresh episodes; the step is "
    "taken back when it is below task.safeguard.margin − task.safeguard.tolerance + "
    "task.safeguard.errors × adapt/paired_error_pct (not logged at step 0, nor with "
    "compare=fixed or the safeguard off).",
    "adapt/paired_error_pct": "The standard error of adapt/paired_margin_pct: the standard "
    "deviation of the episode-by-episode differences over the square root of their number.",
    "adapt/step_scale": "The factor on the step size from this iteration on (1 until the "
    "safeguard takes a step back; × task.safeguard.shrink each time it does, × "
    "task.safeguard.grow after a step kept, never above 1).",
    "adapt/centre_step_rms": "RMS of the iterate's move in this update, in the optimizer's "
    "coordinates (with layer_relative perturbations: in units of each layer's weight RMS).",
    "adapt/reward_pct": "Mean reward % of the iteration's perturbed policies (their score).",
    "adapt/best_member_reward_pct": "Highest reward % among the iteration's perturbed policies.",
    "adapt/averaged_reward_pct": "Mean reward % of the last `convergence.window` perturbed-"
    "policy episodes (the paper's averaged reward per episode; convergence is judged on the "
    "centre's reward % instead).",
    "adapt/cumulative_crashes": "Crashes (collisions + off-road) over the lifetime so far.",
    "adapt/cumulative_lane_violations": "Lane-violation events over the lifetime so far.",
    "adapt/episodes": "Episodes driven over the lifetime so far.",
    "adapt/env_steps": "Environment steps over the lifetime so far.",
    "adapt/km": "Kilometres driven over the lifetime so far.",
    "adapt/driving_time_s": "Simulated driving time (s) over the lifetime so far.",
    "adapt/wall_time_s": "Wall-clock seconds of rollouts and updates so far (across resumes).",
    # task=adapt, per episode (step = episode index over the lifetime, from 0).
    "adapt_episode/reward_pct": "Reward % of each episode, in the order driven (paper Fig. 4).",
    # task=adapt, once at the end.
    "adapt/params": "Parameters of the adapted policy (the optimizer's dimension).",
    "adapt/adapted_params": "Of those, the ones adaptation changes: all, or those of the "
    "last task.last_layers layers.",
    "adapt/noise_scale": "The optimizer's noise scale the run used: optimizer.scale, or the "
    "scale task.action_change_pct calibrated.",
    "adapt/start_action_change_pct": "Mean |Δaction| of the starting policy's perturbed copies "
    "(θ ± scale·Δ) on validation frames, in % of each action's range, at that scale.",
    "adapt/converged": "1 if the centre's reward % reached the convergence level, else 0.",
    "adapt/final_averaged_reward_pct": "Averaged reward % of the last window at the end "
    "(absent when no perturbed policy drove: converged at iteration 0).",
    "adapt/initial_centre_reward_pct": "Centre reward % of the starting policy (iteration 0).",
    "adapt/final_centre_reward_pct": "Centre reward % of the final policy (the centre kept "
    "last: with the safeguard, not necessarily the last one driven).",
    "adapt/last_driven_centre_reward_pct": "Centre reward % of the last centre driven.",
    "adapt/total_undone_steps": "Steps the safeguard took back over the whole run.",
    "adapt/best_centre_reward_pct": "Highest centre reward % over the run.",
    "adapt/centre_iterations": "Centre evaluations (iterations + 1 when the budget ran out).",
    "adapt/total_centre_crashes": "Crashes of the centre's episodes over the whole run (they "
    "are part of adapt/total_crashes).",
    "adapt/total_crashes": "Crashes over the whole run.",
    "adapt/total_lane_violations": "Lane-violation events over the whole run.",
    "adapt/total_episodes": "Episodes over the whole run.",
    "adapt/total_env_steps": "Environment steps over the whole run.",
    "adapt/total_driving_time_s": "Simulated driving time (s) over the whole run.",
    "adapt/total_wall_time_s": "Wall-clock seconds over the whole run.",
    "adapt/target_reward_gain_pct": "Mean over the target test episodes of the adapted "
    "policy's reward % minus the starting policy's on the same episode.",
    "adapt/target_reward_gain_se_pct": "Standard error of that mean (episode to episode).",
    "adapt/target_episodes_better": "Target test episodes the adapted policy drove for more "
    "reward than the starting policy.",
    "adapt/target_episodes_worse": "Target test episodes it drove for less.",
    "adapt/centre_reward_gain_pct": "Mean over the centre's fixed episodes of the final "
    "(kept) centre's reward % minus the starting policy's on the same episode (= final minus "
    "initial centre reward %).",
    "adapt/centre_reward_gain_se_pct": "Standard error of that mean (episode to episode): "
    "the noise the four-case study's gain bar sits in.",
    "adapt/centre_episodes_better": "Fixed centre episodes the final centre drove for more "
    "reward than the starting policy.",
    "adapt/centre_episodes_worse": "Fixed centre episodes it drove for less.",
}
# task=adapt, once at the end, if it converged: the lifetime totals at convergence (Table 3).
for _key, _what in (
    ("iteration", "iteration in which convergence was detected"),
    ("episodes", "episodes"),
    ("steps", "environment steps"),
    ("crashes", "crashes"),
    ("lane_violations", "lane-violation events"),
    ("km", "kilometres driven"),
    ("driving_time_s", "simulated driving seconds"),
    ("wall_time_s", "wall-clock seconds"),
):
    METRICS[f"adapt/until_convergence_{_key}"] = f"Until convergence: {_what}."
# task=adapt, once at the end, before (initial_) and after (final_) adaptation: the target-
# domain test-split losses (paper Table 4) and the braking-scene predictions (Table 5).
for _when, _which in (("initial", "the starting policy"), ("final", "the adapted policy")):
    for _label in ("steering", "throttle", "brake", "total"):
        METRICS[f"adapt/{_when}_test_{_label}_mse"] = (
            f"MSE of {_label} on the target-domain test split, {_which}."
        )
    for _label in ("steering", "throttle", "brake"):
        METRICS[f"adapt/{_when}_scene_{_label}"] = (
            f"Predicted {_label} of {_which} on the stalled-car scene (braking is right)."
        )
    METRICS[f"adapt/{_when}_target_reward_pct"] = (
        f"Closed-loop mean reward % of {_which} over the target-domain test episodes "
        "(task.target_test_episodes of task=evaluate's, full length; not counted in the "
        "lifetime)."
    )
    METRICS[f"adapt/{_when}_target_crash_free_pct"] = (
        f"Percent of those target test episodes {_which} drove without a crash."
    )
    METRICS[f"adapt/{_when}_target_km"] = (
        f"Kilometres {_which} drove in those target test episodes (the reward counts steps, "
        "not distance)."
    )
# task=bc, per epoch (step = epoch; train_* are epoch means with dropout on) and, for test_*,
# once after training. The total is the sum of the three, the paper's "total loss".
for _stage, _what in (
    ("train", "training"),
    ("val", "validation"),
    ("test", "test (target domain)"),
):
    for _label in ("steering", "throttle", "brake", "total"):
        METRICS[f"bc/{_stage}_{_label}_mse"] = (
            f"Mean squared error of {_label} on the {_what} split."
        )


# What `step` means in each namespace: one axis per namespace, so MLflow's charts put like
# with like (four adaptation runs line up by iteration). Metrics logged once at the end of a
# run carry no step. None: the namespace is only ever logged once.
# (axis, what a step is there) per namespace; None: only ever logged once. Namespaces on one
# axis may share a call: es/ beside the loop that drives the optimizer (es_bench/, adapt/,
# search_iteration/), whose iteration k is the optimizer's.
STEP_AXES: dict[str, tuple[str, str] | None] = {
    "es": ("iteration", "iteration of the gradient-free optimizer (from 0)"),
    "es_bench": ("iteration", "iteration of the gradient-free optimizer (from 0)"),
    "collect": None,
    "expert_eval": None,
    "bc": ("epoch", "epoch (from 0)"),
    "evaluate": None,
    "search": ("child_training", "child trainings used so far (the search's budget, from 1)"),
    "search_iteration": (
        "iteration",
        "iteration (es: the optimizer's iteration; random: one draw each), from 0",
    ),
    "adapt": (
        "iteration",
        "iteration of the gradient-free optimizer (from 0; the centre of iteration 0 is the "
        "starting policy)",
    ),
    "adapt_episode": ("episode", "episode index over the adaptation's lifetime (from 0)"),
}


def namespace(name: str) -> str:
    return name.split("/", 1)[0]


# A registered name's `<placeholder>` segment stands for one segment of a logged name.
_PATTERNS = [
    re.compile(re.sub(r"<[a-z_]+>", "[A-Za-z0-9_]+", re.escape(name)))
    for name in METRICS
    if "<" in name
]


def registered(name: str) -> bool:
    """Whether `name` is in METRICS, itself or as an instance of a `<placeholder>` entry."""
    if "<" in name:  # a placeholder entry itself is a template, never a logged name
        return False
    return name in METRICS or any(pattern.fullmatch(name) for pattern in _PATTERNS)


def log_metrics(values: Mapping[str, float], step: int | None = None) -> None:
    """Log registered metrics to the active MLflow run; an unregistered name is a bug, and so
    is a step given to metrics whose namespaces count steps differently (see STEP_AXES).

    With tracking disabled there is no active run, and nothing is logged.
    """
    unknown = sorted(name for name in values if not registered(name))
    if unknown:
        raise KeyError(f"metrics {unknown} are not in gfpas.tracking.metrics.METRICS")
    if step is not None:
        axes = {(STEP_AXES[namespace(name)] or ("none",))[0] for name in values}
        if len(axes) != 1 or "none" in axes:
            raise ValueError(
                f"metrics {sorted(values)} are logged with step={step}, but their namespaces "
                f"count steps on the axes {sorted(axes)}: one axis per call"
            )
    if mlflow.active_run() is not None:
        mlflow.log_metrics({k: float(v) for k, v in values.items()}, step=step)


def markdown_table() -> str:
    lines = [
        "# Logged metrics",
        "",
        "Every metric a gfpas run logs to MLflow, namespaced by task. Generated from",
        "`gfpas.tracking.metrics.METRICS` by `python -m gfpas.tracking.metrics`; edit that table,",
        "not this file.",
        "",
        "## Step axes",
        "",
        "MLflow's `step` means one thing per namespace, so charts in the UI put like with like.",
        "Metrics logged once at the end of a run have no step (MLflow shows step 0).",
        "",
        "| namespace | step |",
        "| --- | --- |",
    ]
    lines += [
        f"| `{ns}/` | {axis[1] if axis else 'none: logged once per run'} |"
        for ns, axis in STEP_AXES.items()
    ]
    lines += ["", "## Metrics", "", "| metric | meaning |", "| --- | --- |"]
    lines += [f"| `{name}` | {meaning} |" for name, meaning in METRICS.items()]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(markdown_table(), end="")
