"""bench/pruning.py: the trials a pruning batch skips, one after the other and in the
server's claim order on W workers."""

from __future__ import annotations

from bench import pruning

# evaluation 0 is pruned by its first trial, evaluation 1 never (threshold 0)
TRIALS = [[-1.0, 5.0, 5.0], [1.0, 1.0, 1.0]]
WALLS = [[1.0] * 3, [1.0] * 3]


def test_the_trial_that_prunes_is_the_first_strictly_below():
    assert pruning.first_below([3.0, 0.0, -1.0], 0.0) == 2
    assert pruning.first_below([0.0, 1.0], 0.0) is None


def test_one_worker_skips_every_trial_after_the_one_below():
    assert pruning.scheduled_skips(TRIALS, WALLS, 0.0, 1) == 2


def test_many_workers_skip_only_what_is_claimed_after_the_low_result():
    # four workers start e0t0, e1t0, e0t1, e1t1 at once; e0t2 is claimed when e0t0 is back
    assert pruning.scheduled_skips(TRIALS, WALLS, 0.0, 4) == 1
    assert pruning.scheduled_skips(TRIALS, WALLS, 0.0, 6) == 0
