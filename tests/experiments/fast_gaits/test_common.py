"""experiments/fast_gaits/common.py: the records every command appends."""

from __future__ import annotations

from pathlib import Path

from experiments.fast_gaits import common


def test_every_record_names_the_cpu_and_kernel_it_was_computed_on(tmp_path: Path) -> None:
    out = tmp_path / "runs.jsonl"
    common.append(out, {"kind": "run", "label": "x"})
    (record,) = common.read(out)
    assert record["label"] == "x" and set(record["platform"]) == {"machine", "cpu", "numpy", "blas_core"}
