"""Architecture search: the reward, the controller's decoding, the child cache, the search
loops end to end on tiny real demonstrations, and resume."""

from __future__ import annotations

import itertools
import json
import pickle
from pathlib import Path

import numpy as np
import pytest
import yaml
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

import gfpas.app
from gfpas.demonstrations import ensure_dataset
from gfpas.es.config import FitnessShaping, OptimizerConfig
from gfpas.es.engine import GradientFreeOptimizer
from gfpas.es.estimators import shape_fitness
from gfpas.models.arch import ArchSpec, ConvLayer, FcLayer
from gfpas.models.builder import INPUT_SHAPE, ArchitectureError, parameter_count
from gfpas.models.data import DemoDataModule, channel_statistics
from gfpas.models.space import ConvSpace, FcSpace, SearchSpace
from gfpas.search import grammar
from gfpas.search.children import ChildRecord, ChildTrainer, ChildTrainingConfig
from gfpas.search.controller import Controller, ControllerConfig, Decoding, lstm_step
from gfpas.search.evaluate import ChildEvaluator, Evaluation
from gfpas.search.fit import Fit
from gfpas.search.halving import HalvingEvaluator, promoted
from gfpas.search.loop import ChildUsed, Growth, SearchIteration, _grow, mutate
from gfpas.search.reward import RewardConfig, reward
from gfpas.search.surrogate import SurrogateEvaluator
from gfpas.search.tally import Tally
from gfpas.tasks import run_task
from gfpas.tasks.search import run_strategy

SEARCH = ["task=search", "preset=smoke", "search_space=tiny", "optimizer.population=2"]


def tiny_space() -> SearchSpace:
    with initialize_config_dir(config_dir=str(gfpas.app.CONF_DIR), version_base="1.3"):
        cfg = compose(config_name="config", overrides=["search_space=tiny"])
    return OmegaConf.to_object(cfg.search_space)


# --- reward ---------------------------------------------------------------------------------


def test_below_the_threshold_only_the_loss_counts():
    cfg = RewardConfig(A=-0.05, mu=2e-7)
    assert reward(cfg, -0.08, 10) == reward(cfg, -0.08, 10_000_000) == -0.08


def test_past_the_threshold_each_parameter_costs_mu_times_the_margin():
    cfg = RewardConfig(A=-0.05, mu=2e-7)
    assert reward(cfg, -0.03, 100_000) == pytest.approx(-0.03 - 2e-7 * 0.02 * 100_000)
    rewards = [reward(cfg, -0.03, n) for n in (1_000, 50_000, 200_000, 1_000_000)]
    assert rewards == sorted(rewards, reverse=True)  # same loss: fewer parameters win


def test_a_larger_network_wins_only_when_its_loss_gain_pays_for_it():
    cfg = RewardConfig(A=-0.05, mu=2e-7)
    small = reward(cfg, -0.04, 100_000)
    # 50,000 more parameters for a loss gain of 0.0001: the penalty outweighs it.
    assert reward(cfg, -0.0399, 150_000) < small
    # The same growth for a gain of 0.005 pays.
    assert reward(cfg, -0.035, 150_000) > small


def test_reward_config_names_the_bad_key():
    with pytest.raises(ValueError, match=r"reward\.param_budget=0"):
        RewardConfig(param_budget=0)
    with pytest.raises(ValueError, match=r"reward\.mu=-1"):
        RewardConfig(mu=-1)


# --- decoding -------------------------------------------------------------------------------


@pytest.mark.parametrize("decoding", ["greedy", "sample"])
def test_every_decoded_child_lies_in_the_space(decoding):
    space = SearchSpace()  # Table 1
    controller = Controller(space, ControllerConfig(decoding=decoding))
    rng = np.random.default_rng(0)
    seen = set()
    for trial in range(60):
        theta = rng.laplace(0, 0.5, controller.dim).astype(np.float32)
        depth = 1 + trial % (grammar.max_depth(space) + 2)  # past the space's maximum too
        spec = controller.decode(theta, depth, seed=trial)
        spec.validate(space)
        assert len(spec.conv) + len(spec.fc) == min(depth, grammar.max_depth(space))
        seen.add(spec.canonical())
    assert len(seen) > 30  # the weights steer the decoding


def test_fc_layers_follow_conv_layers_and_counts_respect_the_space():
    space = tiny_space()
    for seed in range(200):
        spec = grammar.decode(space, 5, grammar.uniform_chooser(np.random.default_rng(seed)))
        spec.validate(space)
        tokens = spec.canonical().split("-")
        kinds = [t[:2] for t in tokens[:-1]]
        assert kinds == sorted(kinds)  # "co" before "fc"
        assert len(spec.conv) + len(spec.fc) == 5  # 3 conv + 2 fc allowed


def test_greedy_decoding_is_a_function_of_the_weights():
    controller = Controller(tiny_space(), ControllerConfig())
    theta = controller.initial_weights(seed=3)
    assert controller.decode(theta, 3).canonical() == controller.decode(theta.copy(), 3).canonical()
    assert controller.dim == theta.size
    # The paper's initialisation: Laplace(0, 0.07) has mean absolute value 0.07.
    assert np.mean(np.abs(Controller(SearchSpace(), ControllerConfig()).initial_weights(0))) == (
        pytest.approx(0.07, rel=0.1)
    )


def test_sampled_decoding_depends_on_its_seed():
    controller = Controller(SearchSpace(), ControllerConfig(decoding=Decoding.sample))
    theta = controller.initial_weights(seed=0)
    draws = {controller.decode(theta, 4, seed=s).canonical() for s in range(10)}
    assert len(draws) > 1
    assert controller.decode(theta, 4, seed=7).canonical() == (
        controller.decode(theta, 4, seed=7).canonical()
    )


# --- the child cache ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def demos(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("demos")
    with initialize_config_dir(config_dir=str(gfpas.app.CONF_DIR), version_base="1.3"):
        cfg = compose(config_name="config", overrides=["task=search", "preset=smoke"])
    return ensure_dataset(cfg.task.data, 0, root)


def make_trainer(demos: Path, cache: Path) -> ChildTrainer:
    stats = channel_statistics(DemoDataModule(demos).splits["train"])
    return ChildTrainer(
        demos, stats, ChildTrainingConfig(epochs=2, train_frames=32, val_frames=16), cache, seed=0
    )


SMALL_CHILD = ArchSpec(conv=[ConvLayer(5, 5, 3, 3, 4, 2, 1.0)], fc=[FcLayer(8, 1.0)])


def test_a_cache_hit_skips_training_across_restarts(demos, tmp_path, monkeypatch):
    trainer = make_trainer(demos, tmp_path / "cache")
    record, hit = trainer.train(SMALL_CHILD)
    assert not hit and len(record.val_total) == 2 and record.r1 == -min(record.val_total)
    assert record.params == (25 * 3 * 4 + 4) + (4 * 10 * 33 * 8 + 8) + (8 * 3 + 3)  # 66x200 → 10x33
    # A new trainer (a restarted search) finds it; fitting again would fail the test.
    restarted = make_trainer(demos, tmp_path / "cache")
    monkeypatch.setattr("lightning.Trainer.fit", lambda *a, **k: pytest.fail("trained again"))
    again, hit = restarted.train(SMALL_CHILD)
    assert hit and again == record
    # A different training config is a different child.
    other = ChildTrainer(
        demos, restarted.channel_stats, ChildTrainingConfig(epochs=3), tmp_path / "cache", seed=0
    )
    assert other.cached(SMALL_CHILD) is None


def test_a_childs_epochs_grow_with_its_depth_and_its_cache_key_names_them(demos, tmp_path):
    stats = channel_statistics(DemoDataModule(demos).splits["train"])
    growing = ChildTrainingConfig(epochs=1, epochs_per_layer=1, train_frames=32, val_frames=16)
    trainer = ChildTrainer(demos, stats, growing, tmp_path / "cache", seed=0)
    deeper = ArchSpec(conv=SMALL_CHILD.conv, fc=[FcLayer(8, 1.0), FcLayer(4, 1.0)])
    assert len(trainer.train(SMALL_CHILD)[0].val_total) == 2  # two layers
    assert len(trainer.train(deeper)[0].val_total) == 3
    # The key is the training a child gets: the two-layer child trains 2 epochs under both
    # rules, so it is one cache entry; the three-layer child is not.
    fixed = ChildTrainer(
        demos, stats, ChildTrainingConfig(epochs=2, train_frames=32, val_frames=16), tmp_path, 0
    )
    assert fixed.key(SMALL_CHILD) == trainer.key(SMALL_CHILD)
    assert fixed.key(deeper) != trainer.key(deeper)
    with pytest.raises(ValueError, match=r"task\.child\.epochs_per_layer=-1 is not allowed"):
        ChildTrainingConfig(epochs_per_layer=-1)


@pytest.mark.parametrize(
    ("train", "val", "overfits"),
    [
        ([0.09, 0.05], [0.08, 0.06], False),  # both fell
        ([0.09, 0.05], [0.06, 0.07], True),  # training fell, validation rose
        ([0.09, 0.07, 0.05], [0.06, 0.04, 0.06], True),  # back where it began
        ([0.05, 0.06], [0.06, 0.07], False),  # training did not fall either
        ([0.05], [0.06], False),  # one epoch: nothing to compare
    ],
)
def test_the_overfitting_check_compares_the_first_and_last_epochs(train, val, overfits):
    record = ChildRecord("k", "arch", 10, -min(val), val, train, 1.0)
    assert record.overfits is overfits


def test_growth_stops_at_a_depth_whose_best_child_overfits():
    growth = Growth(start_depth=1, max_depth=6, window=1, tolerance=0.0)
    extra = {"depth": 2, "history": [-0.04], "depth_best": [-0.05], "growing": True}
    tally = Tally()
    for arch, value, overfits in (("a", -0.05, False), ("b", -0.04, True)):
        evaluation = Evaluation(arch, "trained", value, value, 10, False, arch, overfits)
        tally.record(ArchSpec(), evaluation, 0)
    # Depth 2 beat depth 1, so only the check stops the growth.
    _grow(extra, tally, growth, iteration=3)
    assert extra["growing"] is False and extra["depth"] == 2
    assert "its best child overfits" in tally.decisions[-1]
    # Without the check's verdict the same depth grows.
    extra = {"depth": 2, "history": [-0.04], "depth_best": [-0.05], "growing": True}
    tally.trainings[-1]["overfits"] = False
    _grow(extra, tally, growth, iteration=3)
    assert extra["growing"] is True and extra["depth"] == 3


def test_penalised_children_are_recorded_not_trained(demos, tmp_path, monkeypatch):
    monkeypatch.setattr("lightning.Trainer.fit", lambda *a, **k: pytest.fail("trained"))
    evaluator = ChildEvaluator(
        make_trainer(demos, tmp_path / "cache"), RewardConfig(param_budget=1000)
    )
    big = evaluator(SMALL_CHILD)
    assert big.status == "over_budget" and big.reward < -1 and big.key is None
    bigger = evaluator(ArchSpec(conv=[ConvLayer(1, 1, 1, 1, 4, 1, 1.0)]))
    assert bigger.reward < big.reward  # graded: the optimizer is pushed toward smaller
    collapsed = evaluator(ArchSpec(conv=[ConvLayer(7, 7, 3, 3, 4, 3, 1.0)] * 4))
    assert collapsed.status == "collapsed" and collapsed.reward == -3.0
    assert not (tmp_path / "cache").exists()


@pytest.mark.parametrize(
    ("earlier", "keep", "expected"),
    [
        ([], 0.25, True),  # the first child always
        ([-0.05], 0.25, False),  # second, behind the first: 1 better, not < 0.5
        ([-0.07], 0.25, True),  # second, ahead of the first
        ([-0.07, -0.06, -0.05], 0.5, True),  # 1 better < 0.5 * 4
        ([-0.04, -0.03, -0.05], 0.5, False),  # 2 better, not < 2
        ([-0.04, -0.03, -0.05], 1.0, True),  # keep 1: every child
    ],
)
def test_a_screened_child_is_promoted_if_among_the_best_keep_so_far(earlier, keep, expected):
    assert promoted(-0.06, earlier, keep) is expected


def test_a_halving_screen_trains_in_full_only_the_children_it_promotes(
    demos, tmp_path, monkeypatch
):
    trainer = make_trainer(demos, tmp_path / "cache")  # full training: 2 epochs
    cfg = RewardConfig()
    journal = tmp_path / "halving.json"

    def halving() -> HalvingEvaluator:
        screen = ChildEvaluator(trainer, cfg, epochs=1)
        return HalvingEvaluator(screen, ChildEvaluator(trainer, cfg), 0.5, journal)

    children = [
        ArchSpec(conv=[ConvLayer(k, k, s, s, f, 2, 1.0)], fc=[FcLayer(8, 1.0)])
        for k, s, f in ((5, 3, 4), (3, 3, 2), (5, 2, 4), (3, 2, 2), (7, 3, 2))
    ]
    evaluator = halving()
    evaluator.prefetch(children[:2])  # screens and decides in order, as the calls do
    evaluations = [evaluator(child) for child in children]
    screened = [trainer.cached(child, epochs=1) for child in children]
    assert all(record is not None and len(record.val_total) == 1 for record in screened)
    decided = json.loads(journal.read_text())
    assert list(decided) == [trainer.key(child) for child in children]
    r1s = []
    for child, evaluation, record in zip(children, evaluations, screened, strict=True):
        assert decided[trainer.key(child)]["r1"] == record.r1
        expected = promoted(record.r1, r1s, 0.5)
        r1s.append(record.r1)
        # Identified by the full training's key whether promoted or not: one child, one key.
        assert evaluation.key == trainer.key(child)
        full = trainer.cached(child)
        if expected:
            assert evaluation.status == "trained" and evaluation.epochs == 1 + 2
            assert full is not None and evaluation.r1 == full.r1
        else:
            assert evaluation.status == "screened" and evaluation.epochs == 1
            assert full is None and evaluation.r1 == record.r1
    statuses = [e.status for e in evaluations]
    assert statuses[0] == "trained" and "screened" in statuses
    # A screened child is never the search's best, whatever its reward.
    tally = Tally()
    for step, (child, evaluation) in enumerate(zip(children, evaluations, strict=True)):
        tally.record(child, evaluation, step)
    assert tally.best["status"] == "trained"
    assert tally.child_epochs == sum(e.epochs for e in evaluations)
    # A resumed search (a new evaluator on the journal) gets the same answers, from the cache.
    monkeypatch.setattr("lightning.Trainer.fit", lambda *a, **k: pytest.fail("trained again"))
    again = [halving()(child) for child in children]
    assert [e.status for e in again] == statuses
    assert [(e.reward, e.epochs) for e in again] == [(e.reward, e.epochs) for e in evaluations]


# --- the search end to end ------------------------------------------------------------------


def test_a_tiny_search_improves_on_its_first_iterate(make_cfg, store, tmp_path):
    # window=2: in the 6 iterations of preset=smoke the ES grows past depth 1, where the local
    # search of the default window (5) rarely beats a lucky first child of 1-epoch training.
    overrides = ["task.child_trainings=10", "task.export_name=found", "task.window=2"]
    result = run_task(make_cfg(*SEARCH, *overrides))
    run = store.get_run(result["run_id"])
    history = store.get_metric_history(run.info.run_id, "search_iteration/reward")
    rewards = [m.value for m in sorted(history, key=lambda m: m.step)]
    # The first iterate's child against the children first trained after its iteration (what
    # moving the controller found), strictly: the best over all children includes the first.
    used = store.get_metric_history(run.info.run_id, "search_iteration/child_trainings")
    by_the_first = int(min(used, key=lambda m: m.step).value)
    trained = json.loads(
        Path(store.download_artifacts(run.info.run_id, "search/trainings.json")).read_text()
    )
    later = [t["reward"] for t in trained[by_the_first:]]
    assert later and max(later) > rewards[0]
    assert result["best_reward"] == max(t["reward"] for t in trained)
    assert result["child_trainings"] >= 10
    assert run.data.metrics["search/final_child_trainings"] == result["child_trainings"]
    trainings = store.get_metric_history(run.info.run_id, "search/training_best_reward")
    assert len(trainings) == result["child_trainings"]
    assert run.data.tags["gfpas.search.current_arch"].endswith("out3")
    # Every decision is in the run; the best child is exported as a model config.
    decisions = Path(store.download_artifacts(run.info.run_id, "search/decisions.txt"))
    assert "stop" in decisions.read_text()
    iterations = json.loads(
        Path(store.download_artifacts(run.info.run_id, "search/iterations.json")).read_text()
    )
    assert [i["reward"] for i in iterations] == pytest.approx(rewards)
    assert all(i["arch"].endswith("out3") for i in iterations)
    exported = OmegaConf.load(tmp_path / "conf" / "model" / "found.yaml")
    assert exported.name == "found" and exported.search_space == "tiny"
    assert ArchSpec.from_dict(OmegaConf.to_container(exported)).canonical() == result["best_arch"]


@pytest.mark.parametrize("strategy", ["es", "random", "evolution"])
def test_a_search_with_a_halving_screen_counts_each_childs_screen_and_full_epochs(
    make_cfg, store, strategy
):
    overrides = [
        f"task.strategy={strategy}",
        "task.child_trainings=6",
        "task.child.epochs=2",
        "task.halving.epochs=1",
        "task.halving.keep=0.5",
    ]
    result = run_task(make_cfg(*SEARCH, *overrides))
    run = store.get_run(result["run_id"])
    assert run.data.tags["gfpas.search.halving"] == "1 epochs, keep 0.5"
    trained = json.loads(
        Path(store.download_artifacts(run.info.run_id, "search/trainings.json")).read_text()
    )
    full = [t for t in trained if t["status"] == "trained"]
    assert len(trained) == result["child_trainings"] == 6
    assert trained[0]["status"] == "trained" and len(full) < len(trained)
    assert {t["epochs"] for t in trained} == {1, 3}  # screened: 1; promoted: 1 + 2
    metrics = run.data.metrics
    assert metrics["search/final_full_trainings"] == len(full)
    assert metrics["search/final_child_epochs"] == sum(t["epochs"] for t in trained)
    assert result["best_reward"] == max(t["reward"] for t in full)


@pytest.mark.parametrize(
    ("strategy", "backend"),
    [
        ("es", "process"),
        # Every strategy hands its children to the workers through evaluator.prefetch, which
        # es-process exercises here; random's and evolution's drawing ahead is checked in
        # make test by test_drawing_ahead_changes_nothing_the_search_decides. These two
        # run in make test-slow, to keep make test near its budget.
        pytest.param("random", "process", marks=pytest.mark.slow),
        pytest.param("evolution", "process", marks=pytest.mark.slow),
        pytest.param("es", "ray", marks=pytest.mark.slow),
    ],
)
def test_the_searchs_children_train_on_the_backends_workers(
    make_cfg, store, monkeypatch, strategy, backend
):
    # Lightning's fit must not run in this process: the backend's workers (spawned processes
    # or Ray actors, which this patch does not reach) train every child.
    monkeypatch.setattr("lightning.Trainer.fit", lambda *a, **k: pytest.fail("trained here"))
    overrides = [
        *SEARCH,
        "task.child_trainings=6",
        f"task.strategy={strategy}",
        f"evaluation.backend={backend}",
        "evaluation.workers=2",
    ]

    def trainings(result) -> list[dict]:
        path = store.download_artifacts(result["run_id"], "search/trainings.json")
        return json.loads(Path(path).read_text())

    first = run_task(make_cfg(*overrides))
    # Exactly the budget, and each child's first use was a training, not a cache hit.
    assert [t["cache_hit"] for t in trainings(first)] == [False] * 6
    # Again from scratch (resume=false) on the same child cache: the same search, every child
    # found in the cache.
    again = run_task(make_cfg(*overrides, "resume=false"))
    assert [t["cache_hit"] for t in trainings(again)] == [True] * 6
    assert [t["key"] for t in trainings(again)] == [t["key"] for t in trainings(first)]
    assert again["best_arch"] == first["best_arch"]


def test_the_exported_model_is_usable_by_name(make_cfg, run_cli, tmp_path):
    overrides = ["task.child_trainings=2", "task.export_name=found", "tracking.enabled=false",
                 "task.export_paper_network=small"]  # fmt: skip
    found = run_task(make_cfg(*SEARCH, *overrides))
    # It says which of the paper's networks it is in the report.
    exported = yaml.safe_load((tmp_path / "conf" / "model" / "found.yaml").read_text())
    assert exported["paper_network"] == "small"
    # A new process loads it by name: the search's best child, with its parameter count.
    lines = run_cli("task=describe", "model=found", "search_space=tiny").stdout.splitlines()
    assert f"model=found  {found['best_arch']}" in lines
    (total,) = [line.split() for line in lines if line.startswith("total")]
    assert total == ["total", f"{found['best_params']:,}"]


def test_growth_adds_a_layer_when_a_depth_converges(make_cfg):
    # window=1, a huge tolerance: every depth converges after two iterations.
    result = run_task(
        make_cfg(
            *SEARCH,
            "task.child_trainings=40",
            "task.window=1",
            "task.tolerance=100",
            "tracking.enabled=false",
        )
    )
    assert any("grow to 2 layers" in d for d in result["decisions"])
    assert any("no better than the shallower best" in d for d in result["decisions"])


@pytest.mark.parametrize("patience", [1, 2])
def test_growth_stops_after_patience_depths_in_a_row_fail_to_beat_the_shallower_best(patience):
    growth = Growth(start_depth=1, max_depth=6, window=1, tolerance=0.0, patience=patience)
    extra = {"depth": 1, "history": [], "depth_best": [], "growing": True}
    tally = Tally()
    # Depth 1 scores -0.05, depth 2 -0.04 (better), depths 3 and 4 -0.06 (worse).
    for best in (-0.05, -0.04, -0.06, -0.06):
        if not extra["growing"]:
            break
        extra["history"] = [best]
        _grow(extra, tally, growth, iteration=0)
    # The rest of the budget goes to depth 2, the best; patience 2 tried depth 4 first.
    assert extra == {**extra, "growing": False, "depth": 2}
    assert extra["depth_best"] == [-0.05, -0.04, -0.06, -0.06][: 2 + patience]


def test_random_search_uses_the_same_budget(make_cfg, store):
    used = {}
    for strategy in ("es", "random"):
        result = run_task(make_cfg(*SEARCH, f"task.strategy={strategy}", "task.child_trainings=4"))
        run = store.get_run(result["run_id"])
        assert run.data.tags["gfpas.search.strategy"] == strategy
        trained = json.loads(
            Path(store.download_artifacts(run.info.run_id, "search/trainings.json")).read_text()
        )
        # The budget counts distinct children: each listed once, whether trained or cached.
        keys = {t["key"] for t in trained}
        assert len(keys) == len(trained) == run.data.metrics["search/final_child_trainings"]
        used[strategy] = result["child_trainings"]
    assert used == {"es": 4, "random": 4}


@pytest.mark.parametrize("strategy", ["es", "random", "evolution"])
def test_a_killed_search_resumes_without_retraining(make_cfg, monkeypatch, strategy):
    overrides = [
        *SEARCH,
        f"task.strategy={strategy}",
        "task.child_trainings=6",
        "tracking.enabled=false",
    ]
    fits = []
    real_fit = __import__("lightning").Trainer.fit

    def counting_fit(self, *args, **kwargs):
        fits.append(1)
        if len(fits) == 4 and not getattr(counting_fit, "killed", False):
            counting_fit.killed = True
            raise KeyboardInterrupt  # killed in the middle of the fourth training
        return real_fit(self, *args, **kwargs)

    monkeypatch.setattr("lightning.Trainer.fit", counting_fit)
    with pytest.raises(KeyboardInterrupt):
        run_task(make_cfg(*overrides))
    resumed = run_task(make_cfg(*overrides))
    # Three children were done before the kill: they are not trained again.
    assert len(fits) == 1 + resumed["child_trainings"]
    monkeypatch.setattr("lightning.Trainer.fit", real_fit)
    # An uninterrupted search in a fresh state directory decides the same.
    fresh = run_task(make_cfg(*overrides, f"paths.state_dir={make_cfg().paths.root_dir}/fresh"))
    assert fresh["best_arch"] == resumed["best_arch"]
    assert fresh["decisions"] == resumed["decisions"]


def test_a_search_config_error_names_the_key(make_cfg):
    from gfpas.schema import validate

    with pytest.raises(ValueError, match=r"task\.child_trainings=0"):
        validate(make_cfg(*SEARCH, "task.child_trainings=0"))
    with pytest.raises(Exception, match="strategy"):
        make_cfg(*SEARCH, "task.strategy=grid")
    with pytest.raises(ValueError, match=r"task\.screen=-1 is not allowed"):
        validate(make_cfg(*SEARCH, "task.screen=-1"))
    with pytest.raises(ValueError, match=r"task\.restarts=true .* task\.screen >= 1"):
        validate(make_cfg(*SEARCH, "task.restarts=true"))


def test_search_experiments_compose(make_cfg):
    for experiment in ("search_small", "search_large"):
        cfg = make_cfg(f"+experiment={experiment}")
        assert cfg.task.name == "search" and cfg.search_space.name == "paper"
    assert make_cfg("+experiment=search_small").reward.param_budget == 252_241
    assert make_cfg("+experiment=search_large").reward.param_budget is None
    json.dumps(OmegaConf.to_container(make_cfg("+experiment=noise_ablation"), resolve=True))


def test_a_strided_1x1_convolution_child_trains(demos, tmp_path):
    # Regression: this child crashed the process (torch's channels-last 1x1 stride-2 backward).
    spec = ArchSpec(conv=[ConvLayer(1, 1, 1, 2, 8, 3, 0.7)])
    record, _ = make_trainer(demos, tmp_path / "cache").train(spec)
    assert np.isfinite(record.r1)


# --- the strategies on the surrogate objective ----------------------------------------------

# Name → overrides; es-explore: the ES with a screen, restarts and elitist jumps
# (gfpas.search.loop.Exploration), screening 8 and converging within 2 iterations so that the
# tests' short budgets see restarts (the benchmark's es-explore row screens 20, window 5).
STRATEGIES = {
    "es": ["task.strategy=es"],
    "es-explore": [
        "task.strategy=es",
        "task.screen=8",
        "task.restarts=true",
        "task.elitist=true",
        "task.window=2",
    ],
    "random": ["task.strategy=random"],
    "evolution": ["task.strategy=evolution"],
}


def surrogate_search(
    make_cfg, state_dir: Path, strategy: str, seed: int, budget: int, observe=None, *overrides
) -> Tally:
    """A search at +experiment=search_small's settings (and `overrides`), scored by the
    surrogate of `seed`."""
    cfg = make_cfg(
        "+experiment=search_small",
        *STRATEGIES[strategy],
        f"task.child_trainings={budget}",
        "task.max_iterations=1000",
        f"seed={seed}",
        *overrides,
    )
    space = OmegaConf.to_object(cfg.search_space)
    evaluator = SurrogateEvaluator(space, OmegaConf.to_object(cfg.reward), seed)
    if observe is None:
        return run_strategy(cfg, evaluator, state_dir)
    return run_strategy(cfg, evaluator, state_dir, observe=observe)


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_a_search_on_the_surrogate_improves_on_its_first_iterates_child(
    make_cfg, tmp_path, strategy
):
    improved = []
    for seed in range(4):
        tally = surrogate_search(make_cfg, tmp_path / str(seed), strategy, seed, budget=60)
        # Iteration 0's child, or (if that one was penalised, so beating it proves nothing)
        # the first child the search trained.
        first = max(tally.iterations[0]["reward"], tally.trainings[0]["reward"])
        improved.append(tally.best_reward > first)
    # Random search and evolution's first population are random draws: one may be the best
    # of a short run by chance (seed 1's first is), so they must improve on most seeds; the
    # ES on every one (with a screen: on the best of the screen's draws).
    assert all(improved) if strategy.startswith("es") else sum(improved) >= 3, improved


def test_decoding_at_depth_4_from_random_weights_picks_different_layers():
    controller = Controller(SearchSpace(), ControllerConfig())
    distinct = [
        len(set(controller.decode(controller.initial_weights(seed), 4).canonical().split("-")))
        - 1  # the output head
        for seed in range(30)
    ]
    assert sum(n > 1 for n in distinct) >= 0.7 * len(distinct)


def test_the_controllers_lstm_step_is_torchs():
    torch = pytest.importorskip("torch")
    cell = torch.nn.LSTMCell(22, 10)
    x, h, c = torch.randn(22), torch.randn(10), torch.randn(10)
    with torch.no_grad():
        h_torch, c_torch = cell(x.view(1, -1), (h.view(1, -1), c.view(1, -1)))
    # torch's gate order i, f, g, o reordered to i, f, o, g, as the controller does.
    order = np.r_[0:20, 30:40, 20:30]
    weight = torch.cat([cell.weight_ih, cell.weight_hh], 1).detach().numpy()[order]
    bias = (cell.bias_ih + cell.bias_hh).detach().numpy()[order]
    h_np, c_np = lstm_step(weight, bias, x.numpy(), h.numpy(), c.numpy())
    np.testing.assert_allclose(h_np, h_torch.view(-1).numpy(), atol=1e-6)
    np.testing.assert_allclose(c_np, c_torch.view(-1).numpy(), atol=1e-6)


@pytest.mark.parametrize("shaping", [None, "utility"])
def test_ranks_bound_every_members_weight_in_the_update(make_cfg, shaping):
    overrides = [] if shaping is None else [f"optimizer.fitness_shaping={shaping}"]
    cfg: OptimizerConfig = OmegaConf.to_object(make_cfg("task=search", *overrides).optimizer)
    # Without an override, the search's default: centred ranks.
    assert cfg.fitness_shaping is FitnessShaping(shaping or "centered_rank")
    engine = GradientFreeOptimizer(cfg)
    state = engine.init(np.zeros(50, np.float32), seed=0)
    population, state = engine.ask(state)
    rng = np.random.default_rng(0)
    # R1 spreads over ~0.01; the penalties of over-budget (−1 to −80) and collapsing (−3)
    # children are hundreds of times larger, and identical children tie.
    values = -0.03 + 0.01 * rng.standard_normal(len(population))
    values[[0, 3, 6]] = [-80.0, -3.0, -1.2]
    values[[1, 2]] = values[4]
    weights = shape_fitness(values, cfg.fitness_shaping)
    # Bounded whatever the penalties: ranks in [−0.5, 0.5]; utilities in [−1/n, 1 − 1/n].
    n = len(values)
    if cfg.fitness_shaping is FitnessShaping.centered_rank:
        assert np.abs(weights).max() <= 0.5
    else:
        assert weights.min() >= -1.0 / n - 1e-12 and weights.max() <= 1.0 - 1.0 / n
        np.testing.assert_allclose(weights[[0, 3, 6]], -1.0 / n)  # the penalised members
    assert weights[1] == weights[2] == weights[4]
    # Only the order of the values counts: their ranks instead (no penalty of any size) move
    # the iterate exactly as the values do.
    _, ranks = np.unique(values, return_inverse=True)
    moved, _ = engine.tell(state, population, values)
    same, _ = engine.tell(state, population, ranks.astype(float))
    np.testing.assert_array_equal(moved.theta, same.theta)


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_every_strategy_uses_exactly_its_budget_of_distinct_children(make_cfg, tmp_path, strategy):
    # 37: the ES's 2K + 1 = 17 evaluations an iteration do not divide it, so its budget runs
    # out inside an iteration.
    tally = surrogate_search(make_cfg, tmp_path, strategy, seed=0, budget=37)
    keys = [t["key"] for t in tally.trainings]
    assert len(keys) == len(set(keys)) == 37
    # Every trained child the search evaluated is one of them: none past the budget.
    assert {i["arch"] for i in tally.iterations if i["status"] == "trained"} <= {
        t["arch"] for t in tally.trainings
    }


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_the_loops_hand_every_iteration_and_child_to_their_observer(make_cfg, tmp_path, strategy):
    records = []
    tally = surrogate_search(make_cfg, tmp_path, strategy, 0, budget=37, observe=records.append)
    used = [r for r in records if isinstance(r, ChildUsed)]
    assert [r.index for r in used] == list(range(1, 38))
    assert [r.evaluation.key for r in used] == [t["key"] for t in tally.trainings]
    steps = [r for r in records if isinstance(r, SearchIteration)]
    # The ES's last, partial iteration is not told, so it has no record.
    assert [(r.step, r.evaluation.arch) for r in steps] == [
        (i["step"], i["arch"]) for i in tally.iterations
    ]
    assert all((r.es is not None) == strategy.startswith("es") for r in steps)


class Epochs(SurrogateEvaluator):
    """The surrogate, its children "trained" one epoch per layer plus one (as
    task.child.epochs=2 epochs_per_layer=1 would)."""

    def _r1(self, spec):
        return super()._r1(spec)._replace(epochs=1 + len(spec.conv) + len(spec.fc))


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_every_strategy_counts_each_childs_epochs_once(make_cfg, tmp_path, strategy):
    cfg = make_cfg(
        "+experiment=search_small",
        *STRATEGIES[strategy],
        "task.child_trainings=37",
        "task.max_iterations=1000",
    )
    space = OmegaConf.to_object(cfg.search_space)
    evaluator = Epochs(space, OmegaConf.to_object(cfg.reward), 0)
    records = []
    tally = run_strategy(cfg, evaluator, tmp_path, observe=records.append)
    each = [1 + _depth(t["arch"]) for t in tally.trainings]
    assert [t["epochs"] for t in tally.trainings] == each
    assert tally.child_epochs == sum(each)
    # The ES meets children again (its centre's child each iteration): they add nothing.
    assert tally.cache_hits > 0 or not strategy.startswith("es")
    used = [r.child_epochs for r in records if isinstance(r, ChildUsed)]
    assert used == list(itertools.accumulate(each))


class Prefetching(SurrogateEvaluator):
    """The surrogate, recording each prefetch and each new trainable child it was asked for
    without a prefetch first."""

    def __init__(self, *args) -> None:
        super().__init__(*args)
        self.prefetched: list[list[str]] = []
        self.not_prefetched = 0

    def prefetch(self, specs) -> None:
        self.prefetched.append([self.budget_key(spec) for spec in specs])

    def __call__(self, spec):
        key = self.budget_key(spec)
        fetched = any(key in keys for keys in self.prefetched)
        self.not_prefetched += key is not None and key not in self.seen and not fetched
        return super().__call__(spec)


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_drawing_ahead_changes_nothing_the_search_decides(make_cfg, tmp_path, strategy):
    overrides = [
        "+experiment=search_small",
        *STRATEGIES[strategy],
        "task.child_trainings=45",
        "task.max_iterations=1000",
        "seed=3",
    ]
    cfg = make_cfg(*overrides)
    space, reward_cfg = OmegaConf.to_object(cfg.search_space), OmegaConf.to_object(cfg.reward)
    plain = run_strategy(cfg, SurrogateEvaluator(space, reward_cfg, 3), tmp_path / "plain")
    # With workers (evaluation.backend=process; run_strategy starts none, the task does) the
    # loops draw ahead and prefetch.
    ahead = Prefetching(space, reward_cfg, 3)
    parallel = make_cfg(*overrides, "evaluation.backend=process")
    assert run_strategy(parallel, ahead, tmp_path / "ahead").to_json() == plain.to_json()
    # Every new child was prefetched, so none trains in the search's own process; several at
    # a time (evolution: those of its random first population; each mutation alone).
    assert ahead.not_prefetched == 0 and max(map(len, ahead.prefetched)) > 1


# Killed at evaluation 20 (within the 30-child budget: most children trained, few penalised),
# and es-explore also at 5, inside its first screen (neither es kill finds a checkpoint to
# resume from: see the next test for that).
@pytest.mark.parametrize(
    ("strategy", "kill_at"), [*((name, 20) for name in STRATEGIES), ("es-explore", 5)]
)
def test_a_search_killed_on_the_surrogate_resumes_to_the_same_result(
    make_cfg, tmp_path, monkeypatch, strategy, kill_at
):
    fresh = surrogate_search(make_cfg, tmp_path / "fresh", strategy, seed=1, budget=30)
    calls = []
    real_call = SurrogateEvaluator.__call__

    def dying_call(self, spec):
        calls.append(1)
        if len(calls) == kill_at:
            raise KeyboardInterrupt
        return real_call(self, spec)

    monkeypatch.setattr(SurrogateEvaluator, "__call__", dying_call)
    with pytest.raises(KeyboardInterrupt):
        surrogate_search(make_cfg, tmp_path / "killed", strategy, seed=1, budget=30)
    monkeypatch.setattr(SurrogateEvaluator, "__call__", real_call)
    resumed = surrogate_search(make_cfg, tmp_path / "killed", strategy, seed=1, budget=30)
    assert [t["key"] for t in resumed.trainings] == [t["key"] for t in fresh.trainings]
    assert resumed.best == fresh.best and resumed.decisions == fresh.decisions


@pytest.mark.parametrize("moment", ["after a jump", "inside screen 2"])
def test_an_exploring_search_killed_after_a_jump_or_in_a_later_screen_resumes_the_same(
    make_cfg, tmp_path, monkeypatch, moment
):
    from gfpas.es.checkpoint import Checkpointer
    from gfpas.search import loop

    calls, marks = [], {"after a jump": [], "inside screen 2": []}
    real_call, real_before, real_screen = (
        SurrogateEvaluator.__call__,
        loop._SearchHooks.before_step,
        loop._SearchHooks._screen,
    )

    def counted_call(self, spec):
        calls.append(1)
        return real_call(self, spec)

    def marking_before(self, state):
        if "jump" in self.extra_state:
            marks["after a jump"].append(len(calls))
        return real_before(self, state)

    def marking_screen(self, iteration):
        if self.extra_state.get("screens", 0) == 1:
            marks["inside screen 2"].append(len(calls))
        return real_screen(self, iteration)

    monkeypatch.setattr(SurrogateEvaluator, "__call__", counted_call)
    monkeypatch.setattr(loop._SearchHooks, "before_step", marking_before)
    monkeypatch.setattr(loop._SearchHooks, "_screen", marking_screen)
    fresh = surrogate_search(make_cfg, tmp_path / "fresh", "es-explore", 0, 150)
    # Killed at the second evaluation after the mark: the jump is in the checkpoint but not
    # made yet, or the screen has started.
    kill_at = marks[moment][-1] + 2

    def dying_call(self, spec):
        calls.append(1)
        if len(calls) == kill_at:
            raise KeyboardInterrupt
        return real_call(self, spec)

    calls.clear()
    monkeypatch.setattr(SurrogateEvaluator, "__call__", dying_call)
    with pytest.raises(KeyboardInterrupt):
        surrogate_search(make_cfg, tmp_path / "killed", "es-explore", 0, 150)
    saved = Checkpointer(tmp_path / "killed").load()
    assert saved is not None, "killed before any checkpoint: the resume would prove nothing"
    if moment == "after a jump":
        assert "jump" in saved.extra
    else:
        assert saved.extra["screen_next"] and saved.extra["screens"] == 1
    monkeypatch.setattr(SurrogateEvaluator, "__call__", real_call)
    resumed = surrogate_search(make_cfg, tmp_path / "killed", "es-explore", 0, 150)
    assert [t["key"] for t in resumed.trainings] == [t["key"] for t in fresh.trainings]
    assert resumed.best == fresh.best and resumed.decisions == fresh.decisions


def test_a_screen_that_uses_the_budget_stops_the_search_there(make_cfg, tmp_path, monkeypatch):
    from gfpas.search import loop

    used_by_screen = []
    real_evaluate = loop._SearchHooks.evaluate

    def evaluate(self, state, population):
        used_by_screen.append(len(self.tally.trainings))
        return real_evaluate(self, state, population)

    monkeypatch.setattr(loop._SearchHooks, "evaluate", evaluate)
    for decoding in ("greedy", "sample"):
        options = ("task.screen=12", f"task.controller.decoding={decoding}")
        used_by_screen.clear()
        surrogate_search(make_cfg, tmp_path / decoding, "es", 0, 40, None, *options)
        screened = used_by_screen[0]  # the children new to the run that the screen used
        # A budget that runs out inside the screen, and one that the screen uses exactly: the
        # search stops in or after the screen (its last draws may cost nothing), never going
        # on to score a centre (under sampled decoding, one child more).
        for budget, decision in (
            (screened - 2, "stop in screen 1"),
            (screened, ("stop in screen 1", "stop after screen 1")),
        ):
            tally = surrogate_search(
                make_cfg, tmp_path / f"{decoding}-{budget}", "es", 0, budget, None, *options
            )
            assert len(tally.trainings) == budget and not tally.iterations
            assert tally.decisions[-1].startswith(decision), tally.decisions


def _depth(arch: str) -> int:
    return sum(layer.startswith(("conv", "fc")) for layer in arch.split("-"))


def _by_iteration(records: list) -> list[tuple[list[ChildUsed], SearchIteration]]:
    """The records of an ES run grouped per iteration: the children first used in it (a
    screen's before its first iteration count with it) and the iteration's record."""
    groups, used = [], []
    for record in records:
        if isinstance(record, ChildUsed):
            used.append(record)
        else:
            groups.append((used, record))
            used = []
    return groups


def test_a_screen_starts_the_es_from_the_best_of_its_drawn_controllers(make_cfg, tmp_path):
    records = []
    tally = surrogate_search(make_cfg, tmp_path, "es", 2, 40, records.append, "task.screen=12")
    screened = [r for r in records[:12] if isinstance(r, ChildUsed)]
    # Twelve draws at depths drawn in 1..12 (all of them new children here).
    assert len(screened) == 12 and len({_depth(r.evaluation.arch) for r in screened}) > 3
    best = max(screened, key=lambda r: r.evaluation.reward)
    first = next(r for r in records if isinstance(r, SearchIteration))
    # The ES's first centre is the best drawn controller: its child, at its depth.
    assert first.evaluation.arch == best.evaluation.arch
    assert first.depth == _depth(best.evaluation.arch)
    assert tally.decisions[0].startswith("screen 1 at iteration 0")


def test_restarts_screen_again_once_the_search_has_converged_after_growth(make_cfg, tmp_path):
    tally = surrogate_search(
        make_cfg,
        tmp_path,
        "es",
        0,
        150,
        None,
        "task.screen=8",
        "task.restarts=true",
        "task.window=2",
    )
    screens = [i for i, d in enumerate(tally.decisions) if d.startswith("screen ")]
    assert len(screens) >= 2, tally.decisions
    # Each screen after the first follows growth's stop and the depth's second convergence.
    for index in screens[1:]:
        assert "converged again" in tally.decisions[index - 1]
        assert any("stop growing" in d for d in tally.decisions[:index])


def test_an_elitist_es_goes_on_from_the_member_whose_child_beat_every_child(make_cfg, tmp_path):
    records = []
    surrogate_search(make_cfg, tmp_path, "es", 0, 120, records.append, "task.elitist=true")
    groups = _by_iteration(records)
    jumps, best = 0, float("-inf")
    for (used, record), (_, after) in itertools.pairwise(groups):
        members = [r for r in used if r.evaluation.key != record.evaluation.key]
        leader = max(members, key=lambda r: r.evaluation.reward, default=None)
        beats = leader is not None and leader.evaluation.reward > max(
            best, record.evaluation.reward
        )
        # (A depth grown after the iteration decodes the jumped-to controller deeper.)
        if beats and after.depth == record.depth:
            jumps += 1
            assert after.evaluation.arch == leader.evaluation.arch
        best = max([best, *(r.best_reward for r in used)])
    assert jumps >= 3


def test_a_mutation_changes_one_decision_of_a_valid_child():
    space = SearchSpace()
    rng = np.random.default_rng(0)
    changed = []
    for _ in range(200):
        choose, parent = grammar.recording(grammar.uniform_chooser(rng))
        grammar.decode(space, int(rng.integers(1, 9)), choose)
        child, made = mutate(space, parent, grammar.max_depth(space), rng)
        child.validate(space)
        assert made != parent and len(child.conv) + len(child.fc) == len(made)
        changed.append(grammar.changed_decisions(parent, made))
    # A new type redraws the layer's other choices, a new depth adds or drops a layer: the
    # rest change exactly one.
    assert np.median(changed) == 1


# --- decoding only children that can train (task.trainable_only) ----------------------------


def _trains(spec: ArchSpec, budget: int | None, input_shape=INPUT_SHAPE) -> bool:
    try:
        params = parameter_count(spec, input_shape)
    except ArchitectureError:
        return False
    return budget is None or params <= budget


def test_decoding_with_fit_draws_children_that_train_where_most_do_not():
    space, budget = SearchSpace(), 252_241
    rng = np.random.default_rng(0)
    for depth in (2, 4, 6):
        plain = [
            _trains(grammar.decode(space, depth, grammar.uniform_chooser(rng)), budget)
            for _ in range(100)
        ]
        fitted = [
            _trains(
                grammar.decode(space, depth, grammar.uniform_chooser(rng), Fit(space, budget)),
                budget,
            )
            for _ in range(100)
        ]
        # Table 1 under PilotNet's budget: most uniform draws collapse or are over it.
        assert np.mean(plain) < 0.3, depth
        assert np.mean(fitted) >= 0.95, depth


def test_fit_never_drops_an_option_that_a_trainable_child_takes():
    """Every child that trains decodes through the fitted grammar unchanged: no decision it
    makes was masked (replaying a masked decision would draw another)."""
    space = SearchSpace(
        name="check",
        conv=ConvSpace(
            filter_height=[1, 5],
            filter_width=[3, 7],
            stride_height=[1, 3],
            stride_width=[2, 3],
            filters=[16, 256],
            max_pool=[1, 3],
            dropout_keep=[1.0],
        ),
        fc=FcSpace(units=[8, 512], dropout_keep=[1.0]),
        max_conv_layers=3,
        max_fc_layers=2,
    )
    input_shape, budget = (3, 30, 60), 60_000
    fit = Fit(space, budget, input_shape=input_shape)
    rng = np.random.default_rng(1)
    checked = 0
    for depth in (1, 2, 3, 4):
        for _ in range(400):
            choose, decisions = grammar.recording(grammar.uniform_chooser(rng))
            spec = grammar.decode(space, depth, choose)
            if not _trains(spec, budget, input_shape):
                continue
            again = grammar.decode(space, depth, grammar.replaying(decisions, rng), fit)
            assert again.canonical() == spec.canonical()
            checked += 1
    assert checked > 200


def test_without_a_budget_fit_masks_only_what_collapses():
    space = SearchSpace()
    rng = np.random.default_rng(2)
    specs = [
        grammar.decode(space, 8, grammar.uniform_chooser(rng), Fit(space, None)) for _ in range(100)
    ]
    assert all(_trains(spec, None) for spec in specs)
    # Parameters are not limited: some children are far over PilotNet's budget.
    assert max(parameter_count(spec) for spec in specs) > 252_241


def test_the_strategies_decode_with_fit_unless_told_not_to(make_cfg, tmp_path):
    penalised = {}
    for trainable_only in (True, False):
        cfg = make_cfg(
            "+experiment=search_small",
            "task.strategy=random",
            "task.child_trainings=20",
            f"task.trainable_only={str(trainable_only).lower()}",
        )
        tally = run_strategy(
            cfg,
            SurrogateEvaluator(
                OmegaConf.to_object(cfg.search_space), OmegaConf.to_object(cfg.reward), 0
            ),
            tmp_path / str(trainable_only),
        )
        statuses = [i["status"] for i in tally.iterations]
        penalised[trainable_only] = sum(s != "trained" for s in statuses) / len(statuses)
    assert penalised[True] < 0.1 < 0.5 < penalised[False]


def test_a_controller_with_fit_pickles_and_decodes_the_same():
    space = SearchSpace()
    controller = Controller(space, ControllerConfig(), Fit(space, 252_241))
    theta = controller.initial_weights(3)
    before = controller.decode(theta, 4).canonical()
    assert pickle.loads(pickle.dumps(controller)).decode(theta, 4).canonical() == before


def test_where_nothing_fits_the_budget_fit_still_keeps_the_map_from_collapsing():
    # Three conv layers leave a 24×1×20 map; a fourth of these choices makes it 16×1×14. With
    # pool 1 the child has 252,363 parameters (over the budget by 122), pools 2 and 3 collapse
    # the map: the over-budget option stays, the collapsing ones do not.
    fit = Fit(SearchSpace(), 252_241)
    placed = ArchSpec(
        conv=[
            ConvLayer(7, 3, 3, 1, 32, 1, 0.3),
            ConvLayer(7, 7, 1, 3, 128, 1, 0.5),
            ConvLayer(5, 3, 2, 1, 24, 3, 0.3),
        ]
    )
    chosen = dict(filter_height=1, filter_width=7, stride_height=3, stride_width=1, filters=16)
    offered = fit.at(placed, 4).options("conv", chosen, "max_pool", [1, 2, 3])
    assert offered.tolist() == [True, False, False]


def test_an_evolution_whose_first_population_takes_the_budget_says_it_is_random_search(
    make_cfg, tmp_path, caplog
):
    # 20 child trainings against a population of 20 (preset=quick's until it was set to 10).
    population = "task.evolution.population=20"
    at_budget = surrogate_search(make_cfg, tmp_path / "20", "evolution", 0, 20, None, population)
    assert "so this evolution is random search" in caplog.text
    assert (
        at_budget.to_json() == surrogate_search(make_cfg, tmp_path / "r", "random", 0, 20).to_json()
    )
    caplog.clear()
    surrogate_search(make_cfg, tmp_path / "21", "evolution", 0, 21, None, population)
    assert "random search" not in caplog.text
    # preset=quick's own population mutates within its budget.
    quick = surrogate_search(make_cfg, tmp_path / "q", "evolution", 0, 20)
    assert "random search" not in caplog.text
    assert quick.to_json() != at_budget.to_json()
