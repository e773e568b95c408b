"""The fast-gait study of issue 11, point 7: the commands of ``bench/fast_gaits.py``, one
module per kind of work."""
