"""Training-order sampling: plain shuffles and oversampling of a rare action."""

import numpy as np
import pytest

from gfpas.models.balance import BalanceConfig, balance_weights
from gfpas.models.data import EpochShuffle


def labels_with_braking(frames: int, braking: int) -> np.ndarray:
    labels = np.zeros((frames, 3), dtype=np.float32)
    labels[:braking, 2] = 1.0
    return labels


def test_balanced_epoch_draws_the_rare_action_at_its_share():
    labels = labels_with_braking(1000, 10)  # 1 % hard braking
    weights = balance_weights(labels, BalanceConfig("brake", 0.5, 0.2))
    assert weights is not None and weights.sum() == pytest.approx(1.0)
    drawn = np.array(list(EpochShuffle(len(labels), seed=3, weights=weights)))
    assert len(drawn) == len(labels)
    share = float(np.mean(drawn < 10))
    assert 0.17 < share < 0.23  # 200 expected of 1000 draws; binomial sd 13
    # Every braking frame is drawn, and ordinary frames still make up the rest.
    assert set(range(10)) <= set(drawn.tolist())


def test_no_rare_frames_or_share_already_met_leaves_plain_shuffling():
    assert balance_weights(labels_with_braking(100, 0), BalanceConfig("brake", 0.5, 0.2)) is None
    assert balance_weights(labels_with_braking(100, 30), BalanceConfig("brake", 0.5, 0.2)) is None


def test_draws_are_a_function_of_seed_and_epoch():
    weights = balance_weights(labels_with_braking(200, 4), BalanceConfig("brake", 0.5, 0.3))
    first, again = EpochShuffle(200, 7, weights), EpochShuffle(200, 7, weights)
    epoch0 = list(first)
    first.set_epoch(1)
    again.set_epoch(1)
    assert list(first) == list(again) != epoch0
    plain = list(EpochShuffle(200, 7))
    assert sorted(plain) == list(range(200))  # without weights: a permutation


def test_balance_label_and_share_are_checked():
    with pytest.raises(ValueError, match=r"balance\.label='speed'.*throttle, brake"):
        BalanceConfig(label="speed")
    with pytest.raises(ValueError, match=r"task\.balance\.share=1\.0"):
        BalanceConfig(share=1.0)
