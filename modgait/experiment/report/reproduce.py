"""The section "Reproduce": the commands that rewrite the report, audit the data and
continue the measurements, and the input files the report reads."""

from __future__ import annotations

from modgait.experiment.report.data import ReportData

REPORT_COMMAND = "modgait experiment report --from experiments/"
AUDIT_PER_RUN, AUDIT_SAMPLE = 2, 200  # the Reproduce audit: trials of every run, and a random sample more
AUDIT_COMMAND = (f"modgait experiment audit --from experiments/ --per-run {AUDIT_PER_RUN} --sample {AUDIT_SAMPLE} "
                 "--procs 2 --out experiments/audit.json")
REPLAY_COMMAND = "modgait experiment audit --from experiments/ --replay --out experiments/audit.json"


def reproduce(data: ReportData) -> list[str]:
    c = data.config
    return ["## Reproduce", "",
            "Rewrite this file, `experiments/tuning-pass.json` and `experiments/curves-*.png` from the committed "
            "inputs (no simulation, no server):", "",
            "```", REPORT_COMMAND, "```", "",
            "Check that the committed trials are what this checkout's simulator gives (re-simulates "
            f"{AUDIT_PER_RUN} trials of every run and a random sample of {AUDIT_SAMPLE} more, problem + params + seed, and compares each fitness bit for bit), and with `--replay` that every "
            "run's vectors are what its optimiser asks (rebuilds each run's optimiser from its algorithm, options and "
            "seed as the task manager does, tells it the stored fitnesses in order and compares every asked vector "
            "with the stored one, float for float on the data's own kind of CPU, to 1e-9 on a CPU whose BLAS kernel rounds "
            "otherwise, which it counts apart and `--exact` refuses (docs/optimisers.md, \"On another CPU\"); all runs, "
            "no simulation, seconds); each exits 1 on any difference and "
            "writes what it checked to `experiments/audit.json`, which the provenance above cites:",
            "", "```", AUDIT_COMMAND, REPLAY_COMMAND, "```", "",
            "Both hold bit for bit only on the kind of arithmetic that made the data: numpy's OpenBLAS picks its "
            "kernel by CPU, and another kernel rounds matrix products otherwise. On another kernel the CPG's trials "
            "still re-simulate bit for bit, the Fourier and LSM trials (whose controllers multiply matrices) differ, "
            "and the optimisers' asks agree only to rounding, or for a few CMA-ES runs not at all. Both audits of "
            "this data on an AMD EPYC machine are committed in `experiments/audit-amd-epyc.json`; "
            "docs/optimisers.md (\"On another CPU\") gives the figures.", "",
            "Continue or redo the measurements (a server and workers, then the runs, then the export; finished runs "
            "are reused, interrupted ones resumed):", "",
            "```",
            "modgait server --port 8642 --data-dir RUN_DATA &",
            "modgait worker --server http://127.0.0.1:8642 --procs 2 &",
            "modgait experiment run --tuning --server http://127.0.0.1:8642",
            f"modgait experiment run --server http://127.0.0.1:8642 --seeds {len(c.seeds)} -j 3",
            "modgait experiment export --server http://127.0.0.1:8642 --tuning --to experiments/",
            REPORT_COMMAND, "```", ""]


def report_inputs(data: ReportData) -> list[str]:
    """The files of experiments/ the report reads (dataset.load, read_meta)."""
    from modgait.experiment import dataset
    from modgait.experiment.audit import RECORD

    return [dataset.EVALUATIONS, dataset.RUNS, dataset.HELD_OUT] + ([RECORD] if data.audit else [])
