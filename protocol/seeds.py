"""Trial-seed derivation, shared by the server (which assigns every trial its seed) and
by anything that must reproduce a run's trials without a server (benches, held-out
re-evaluation). Part of the wire contract: change it and stored runs no longer replay."""

from __future__ import annotations

import hashlib

SEED_MODULUS = 2**31
# Held-out trials (a run's vectors evaluated again, on trials no optimisation used) are the
# derivation for the run's seed offset by this root: runs are seeded below it, so no run's
# trials ever see these seeds. Server validations and local re-evaluations share it.
HELD_OUT_ROOT = 9_000_000


def derive_seed(run_seed: int, index: int, trial: int) -> int:
    """Trial seed in [0, 2**31), a pure function of (run seed, evaluation index, trial).

    A hash (not Python's randomised ``hash``) so every process and machine agrees.
    """
    digest = hashlib.blake2b(f"modgait:{run_seed}:{index}:{trial}".encode(), digest_size=8).digest()
    return int.from_bytes(digest, "big") % SEED_MODULUS


def held_out_run_seed(run_seed: int) -> int:
    """The seed whose derived trial seeds are run `run_seed`'s held-out trials."""
    return HELD_OUT_ROOT + int(run_seed)
