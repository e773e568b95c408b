"""The fast-gait study of issue 11, point 7 (experiments/fast-gaits.md), beside its data
(experiments/fast-gait-exploration.jsonl): ``python -m experiments.fast_gaits COMMAND``, one
module per kind of work (cli.py lists the commands). A lab notebook, not part of the product:
nothing imports it, and it is not installed."""
