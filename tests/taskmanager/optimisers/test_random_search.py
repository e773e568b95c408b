"""Random search: batches of uniform samples."""

from __future__ import annotations

import numpy as np
from modgait.taskmanager.optimisers import make_optimiser


def test_batch_size_default_and_option(bench) -> None:
    assert len(make_optimiser("random", 1, seed=0).ask()) == 4  # 4n, at least 4
    assert len(make_optimiser("random", 7, seed=0).ask()) == 28
    assert len(make_optimiser("random", 7, seed=0, options={"batch_size": 3}).ask()) == 3


def test_samples_are_uniform_and_fresh(bench) -> None:
    opt = make_optimiser("random", 2, seed=1, options={"batch_size": 500})
    batches = bench.drive(opt, bench.sphere, 5000)
    samples = np.concatenate(batches)
    assert len(np.unique(samples, axis=0)) == len(samples)
    counts, _ = np.histogram(samples[:, 0], bins=10, range=(-1, 1))
    assert counts.min() > 400 and counts.max() < 600  # 500 expected per bin
    assert not opt.done
