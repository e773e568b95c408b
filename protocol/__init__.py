"""The shared protocol layer of modgait, below server, worker, task manager and CLI.

It holds what every side of the HTTP contract must agree on and nothing else: the wire
models (`protocol.wire`), the status vocabularies with their final sets
(`protocol.status`), the HTTP client (`protocol.client`), the trial-seed derivation
(`protocol.seeds`) and the aggregate rule that makes an evaluation's fitness from its
trials (`protocol.aggregates`). It imports no other modgait package.
"""

__version__ = "0.1.0"
