"""experiments/fast_gaits/scans.py: the scans' arithmetic and their one-line results."""

from __future__ import annotations

import pytest

from experiments.fast_gaits import scans


def test_expected_min_of_three_is_the_order_statistic_mean() -> None:
    # P(min = 1) = 1 - (2/3)^3 = 19/27, P(min = 2) = 7/27, P(min = 3) = 1/27
    assert scans.expected_min([3.0, 1.0, 2.0]) == pytest.approx((19 * 1 + 7 * 2 + 1 * 3) / 27)
    assert scans.expected_min([5.0] * 4) == pytest.approx(5.0)
    assert scans.expected_min([1.0, 9.0], k=1) == pytest.approx(5.0)  # one draw: the mean


def test_mirror_images_of_a_quadruped_phase_pattern() -> None:
    fast = (0.5, -0.25, -0.5)  # psi_2..4 / pi of legs left-back, right-front, right-back
    assert scans.mirrored_phases(fast, scans.MIRRORS["left-right"]) == (-0.25, 0.25, 0.75)
    assert scans.mirrored_phases(fast, scans.MIRRORS["front-back"]) == (-0.5, 1.0, -0.75)
    assert scans.mirrored_phases(fast, scans.MIRRORS["both"]) == (0.25, 1.0, 0.5)
    trot = (1.0, 1.0, 0.0)  # diagonal pairs in phase: its own image under both swaps
    assert scans.mirrored_phases(trot, scans.MIRRORS["both"]) == trot


def test_the_phase_lattice_covers_each_period_once() -> None:
    lattice = scans.phase_lattice(8)
    assert len(lattice) == 512 == len(set(lattice))
    axis = sorted({p[0] for p in lattice})
    assert axis[0] == -0.75 and axis[-1] == 1.0  # -1 is the same lag as +1


def test_phase_scan_line_reads_the_own_pattern_and_its_images() -> None:
    points = [{"psi": list(p), "fitness": 1.0} for p in scans.phase_lattice(4)]
    value = {(0.5, -0.5, -0.5): 9.0, (0.0, 0.5, 1.0): 10.5}
    for p in points:
        p["fitness"] = value.get(tuple(p["psi"]), 1.0)
    points.sort(key=lambda p: -p["fitness"])
    record = {"run": "x:1:2", "steps": 4, "points": points, "params": [0.0] * 9 + [0.45, -0.55, -0.6],
              "rescored": [{"psi": [0.0, 0.5, 1.0], "fitness": 10.1}]}
    line = scans.phase_scan_line(record)
    assert scans.lattice_key([-1.0, 0.45, 1 / 3 - 1e-12], 6) == (3, 1, 1)  # -1 is +1; rounding-safe
    assert "64 lattice points" in line and "1 at 10 m or more" in line
    assert "own phases (0.5, -0.5, -0.5) 9.00" in line  # snapped to the lattice
    assert "left-right (0.0, 0.5, 1.0) 10.50" in line
    assert "(min of 3): (0.0, 0.5, 1.0) 10.10" in line


def test_held_out_again_says_how_many_trials_repeat_bit_for_bit() -> None:
    record = {"line": 71, "label": "grid-cma-es-snake", "seed": 0, "budget": 1440, "stored_platform": None,
              "stored": [10.11, 10.29, 10.05], "trials": [10.11, 10.29, 10.0]}
    assert scans.held_out_again_line(record) == (
        "held-out-again line 71 (grid-cma-es-snake seed 0 budget 1440, stored on a machine not recorded): "
        "2 of 3 held-out trials bit for bit; max difference 0.05 m")
    here = {**record, "stored_platform": {"cpu": "AMD EPYC"}, "trials": record["stored"]}
    assert 'stored on {"cpu": "AMD EPYC"}): 3 of 3 held-out trials bit for bit; max difference 0 m' in (
        scans.held_out_again_line(here))
