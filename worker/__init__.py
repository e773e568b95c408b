"""modgait workers: processes that pull trials from the task server, simulate them and post
the results (see docs/workers.md).

    from modgait.worker import PoolConfig, WorkerConfig, run_workers
    run_workers(PoolConfig(server="http://10.0.0.5:8642", token="...", procs=4))
"""

from modgait.worker.loop import FatalWorkerError, Worker, WorkerConfig, WorkerStats
from modgait.worker.pool import PoolConfig, default_procs, make_worker_id, run_workers
from modgait.worker.shutdown import ColdShutdown, Shutdown

__all__ = [
    "ColdShutdown",
    "FatalWorkerError",
    "PoolConfig",
    "Shutdown",
    "Worker",
    "WorkerConfig",
    "WorkerStats",
    "default_procs",
    "make_worker_id",
    "run_workers",
]
