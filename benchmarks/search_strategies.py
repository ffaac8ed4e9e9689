"""The search strategies (task.strategy=es|random|evolution) on the surrogate objective
(gfpas.search.surrogate), where child-training noise is not the obstacle, at the settings of
`+experiment=search_small` (Table 1's space, PilotNet's 252,241-parameter budget).

Two tables:

1. Locality of the ES controller: at each depth, over controllers drawn from the paper's
   Laplace(0, 0.07) initialisation, how many of an iteration's 2K perturbed controllers decode
   a child other than the centre's, how many decisions they change, and how often one update
   (told the surrogate's rewards) changes the centre's child; for the search's optimizer config
   (conf/optimizer/search.yaml) and for the paper's noise with Adam (optimizer=laplace).
2. Per strategy, mean ± sd over seeds of the best reward after 25/50/100/200 distinct children
   (the budget unit of every strategy), and the mean number of children each needs to reach
   random search's best at 200 on the same seed (a seed that never does counts as 201), with
   the standard error of that mean over the seeds, and that count's mean difference from
   random search's own, paired by seed, with its standard error.

Seed s runs every strategy with seed s on the surrogate drawn with seed 1000 + s.

    python benchmarks/search_strategies.py [--seeds 10] [--budget 200]
    # other seeds, some rows, and a variant of your own (NAME=OVERRIDE[,OVERRIDE...]):
    python benchmarks/search_strategies.py --first-seed 100 --strategies es,random \
        --variant screen20=task.strategy=es,task.screen=20
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
from hydra import compose, initialize_config_dir
from omegaconf import DictConfig, OmegaConf

from gfpas.app import CONF_DIR
from gfpas.es.engine import GradientFreeOptimizer
from gfpas.search import grammar
from gfpas.search.controller import Controller
from gfpas.search.surrogate import SurrogateEvaluator
from gfpas.search.tally import Tally
from gfpas.tasks.search import decoding_fit, run_strategy

# Evolution's population here: preset=paper's 20, a tenth of the 200 evaluations (the default,
# preset=quick's 10, is half of quick's 20 child trainings).
EVOLUTION_POPULATION = "task.evolution.population=20"
# Name → overrides of `+experiment=search_small`; es-explore: the ES starting from the best
# of 20 drawn controllers, restarting from new screens and jumping to a member that found a new
# best child (gfpas.search.loop.Exploration); es-gaussian: the ES with Gaussian perturbations of
# Laplace(0, 0.005)'s standard deviation (0.005·√2, to follow conf/optimizer/search.yaml's
# scale), the paper's Fig. 3b comparison on this benchmark; es-sample: the ES with sampled
# decoding; *-all: decoding every option of the space (task.trainable_only=false), children
# that collapse or are over the budget included.
STRATEGIES = {
    "es": ["task.strategy=es"],
    "es-explore": ["task.strategy=es", "task.screen=20", "task.restarts=true", "task.elitist=true"],
    "es-gaussian": ["task.strategy=es", "optimizer.noise=gaussian", "optimizer.scale=0.00707"],
    "es-sample": ["task.strategy=es", "task.controller.decoding=sample"],
    "random": ["task.strategy=random"],
    "evolution": ["task.strategy=evolution", EVOLUTION_POPULATION],
    "es-all": ["task.strategy=es", "task.trainable_only=false"],
    "random-all": ["task.strategy=random", "task.trainable_only=false"],
    "evolution-all": [
        "task.strategy=evolution",
        EVOLUTION_POPULATION,
        "task.trainable_only=false",
    ],
}
CHECKPOINTS = (25, 50, 100, 200)
SURROGATE_SEED_OFFSET = 1000


def search_config(*overrides: str) -> DictConfig:
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(
            config_name="config",
            overrides=["+experiment=search_small", "tracking.enabled=false", *overrides],
        )


def search(cfg: DictConfig, budget: int) -> tuple[np.ndarray, Tally]:
    """The run's tally, and its best reward after each of its first `budget` distinct
    children (the last value carried on if the strategy stopped early; -inf before the
    first)."""
    space = OmegaConf.to_object(cfg.search_space)
    evaluator = SurrogateEvaluator(
        space, OmegaConf.to_object(cfg.reward), cfg.seed + SURROGATE_SEED_OFFSET
    )
    with tempfile.TemporaryDirectory() as state_dir:
        tally = run_strategy(cfg, evaluator, Path(state_dir))
    rewards = [t["reward"] for t in tally.trainings]
    curve = np.maximum.accumulate(np.asarray(rewards, dtype=float))
    # A search that trained no child (every child it met penalised) has no best: -inf.
    last = curve[-1] if curve.size else -np.inf
    return np.concatenate([curve, np.full(budget - curve.size, last)])[:budget], tally


def locality(optimizer: str, depths: tuple[int, ...], centres: int) -> list[str]:
    """Table 1's rows for one optimizer config ("" for the search's own)."""
    cfg = search_config(f"optimizer={optimizer}") if optimizer else search_config()
    space = OmegaConf.to_object(cfg.search_space)
    controller = Controller(space, OmegaConf.to_object(cfg.task.controller), decoding_fit(cfg))
    engine = GradientFreeOptimizer(OmegaConf.to_object(cfg.optimizer))
    evaluator = SurrogateEvaluator(space, OmegaConf.to_object(cfg.reward), SURROGATE_SEED_OFFSET)
    rows = []
    for depth in depths:
        decisions, changed, moved = [], [], []
        for seed in range(centres):
            state = engine.init(controller.initial_weights(seed), seed)
            population, state = engine.ask(state)
            _, centre = controller.decode_decisions(state.theta, depth)
            decisions.append(sum(map(len, centre)))
            values = []
            for j in range(len(population)):
                spec, made = controller.decode_decisions(population.candidate(j), depth)
                changed.append(grammar.changed_decisions(centre, made))
                values.append(evaluator(spec).reward)
            state, _ = engine.tell(state, population, np.asarray(values))
            moved.append(controller.decode_decisions(state.theta, depth)[1] != centre)
        n = np.asarray(changed)
        rows.append(
            f"{optimizer or 'search':<9} {depth:>5} {np.mean(decisions):>9.1f} "
            f"{np.mean(n > 0):>8.2f} {n.mean():>8.2f} {np.mean((n >= 1) & (n <= 2)):>8.2f} "
            f"{np.mean(moved):>10.2f}"
        )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--budget", type=int, default=200)
    parser.add_argument("--centres", type=int, default=20)
    parser.add_argument("--max-iterations", type=int, default=1000)
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument(
        "--strategies",
        default=",".join(STRATEGIES),
        help="comma-separated rows to run (random is always run: the others are read against it)",
    )
    parser.add_argument(
        "--variant",
        action="append",
        default=[],
        metavar="NAME=OVERRIDE[,OVERRIDE...]",
        help="an extra row: a name and its overrides of +experiment=search_small",
    )
    args = parser.parse_args()
    unknown = sorted(set(args.strategies.split(",")) - set(STRATEGIES))
    if unknown:
        parser.error(f"--strategies: unknown {unknown}; allowed: {', '.join(STRATEGIES)}")
    rows = {name: STRATEGIES[name] for name in args.strategies.split(",")}
    rows.setdefault("random", STRATEGIES["random"])
    for variant in args.variant:
        name, _, overrides = variant.partition("=")
        if not name or not overrides or name in STRATEGIES:
            parser.error(
                f"--variant {variant!r}: expected NAME=OVERRIDE[,OVERRIDE...] with a NAME "
                f"other than the built-in rows ({', '.join(STRATEGIES)})"
            )
        rows[name] = overrides.split(",")
    seeds = range(args.first_seed, args.first_seed + args.seeds)

    print("Locality of the ES controller's perturbations (per centre: one iteration, 2K members)")
    print(
        f"{'optimizer':<9} {'depth':>5} {'decisions':>9} {'differ':>8} {'changed':>8} "
        f"{'1-2':>8} {'step moves':>10}"
    )
    for optimizer in ("", "laplace"):
        for row in locality(optimizer, (1, 2, 4, 8), args.centres):
            print(row)

    checkpoints = [n for n in CHECKPOINTS if n <= args.budget]
    curves: dict[str, np.ndarray] = {}
    seconds: dict[str, float] = {}
    during: list[str] = []
    for strategy, overrides in rows.items():
        started = time.perf_counter()
        runs = [
            search(
                search_config(
                    *overrides,
                    f"task.child_trainings={args.budget}",
                    # ES iterations (random, evolution: 2K + 1 draws each): a cap that an ES
                    # revisiting known children for long reaches before the budget.
                    f"task.max_iterations={args.max_iterations}",
                    f"seed={seed}",
                ),
                args.budget,
            )
            for seed in seeds
        ]
        seconds[strategy] = time.perf_counter() - started
        curves[strategy] = np.stack([curve for curve, _ in runs])
        iterations = [i for _, tally in runs for i in tally.iterations]
        if iterations and "changed_fraction" in iterations[0]:
            stats = [
                np.mean([i[key] for i in iterations])
                for key in ("changed_fraction", "changed_decisions", "one_or_two_changed")
            ]
            ended = [len(tally.trainings) < args.budget for _, tally in runs]
            during.append(
                f"{strategy:<13} {len(iterations):>10} {stats[0]:>8.2f} {stats[1]:>8.2f} "
                f"{stats[2]:>8.2f} {sum(ended):>13}"
            )
    print(
        "\nLocality during the searches (mean over all iterations of all seeds; 'stopped "
        "early': seeds whose ES reached --max-iterations before the budget)"
    )
    print(
        f"{'strategy':<13} {'iterations':>10} {'differ':>8} {'changed':>8} {'1-2':>8} "
        f"{'stopped early':>13}"
    )
    print("\n".join(during))

    target = curves["random"][:, -1]
    print(
        f"\nBest reward after N distinct children, mean ± sd over seeds {seeds.start}-"
        f"{seeds.stop - 1}; "
        f"'to random@{args.budget}': children needed to reach random search's best at "
        f"{args.budget} on the same seed (never: counted as {args.budget + 1}), with se, the "
        f"standard error of that mean; 'vs random': the mean over seeds of that count minus "
        f"random search's own on the same seed, ± its standard error (paired by seed)"
    )
    header = " ".join(f"{f'N={n}':>17}" for n in checkpoints)
    print(
        f"{'strategy':<13} {header} {f'to random@{args.budget}':>16} {'se':>5} "
        f"{'vs random':>13} {'reached':>8} {'s':>6}"
    )
    random_needed = children_to_reach(curves["random"], target, args.budget)
    for strategy, curve in curves.items():
        cells = " ".join(
            f"{curve[:, n - 1].mean():>8.5f} ± {curve[:, n - 1].std():.5f}" for n in checkpoints
        )
        needed = children_to_reach(curve, target, args.budget)
        paired = needed - random_needed
        reached = (needed <= args.budget).sum()
        print(
            f"{strategy:<13} {cells} {needed.mean():>16.1f} {standard_error(needed):>5.1f} "
            f"{f'{paired.mean():+.1f} ± {standard_error(paired):.1f}':>13} "
            f"{f'{reached}/{args.seeds}':>8} {seconds[strategy]:>6.1f}"
        )


def children_to_reach(curve: np.ndarray, target: np.ndarray, budget: int) -> np.ndarray:
    """Per seed, the children a run needed for its best to reach `target` on that seed
    (budget + 1 where it never did)."""
    reached = curve >= target[:, None]
    return np.where(reached.any(axis=1), reached.argmax(axis=1) + 1, budget + 1)


def standard_error(values: np.ndarray) -> float:
    """The standard error of the mean over seeds, from the sample sd (ddof=1: it estimates the
    spread of seeds not run; the table's "± sd" cells describe the seeds run)."""
    return float(values.std(ddof=1) / np.sqrt(len(values))) if len(values) > 1 else float("nan")


if __name__ == "__main__":
    main()
