"""
A Dask worker preload: the simulator loaded and warmed up when a worker starts.

A fresh worker process imports numpy, numba and this package and loads the
compiled kernels from numba's cache (or compiles them) the first time a run
needs them, so a study's first tasks on it run slower than the rest; a local
pool's processes, forked from the study's own, inherit much of that.  This
module moves the work to the worker's start, where a cluster that serves
many studies pays it once::

    dask worker tcp://HOST:8786 --nthreads 1 --preload consensus_sim.dask_worker

or ``LocalCluster(..., preload=['consensus_sim.dask_worker'])``, or Dask's
``distributed.worker.preload`` setting, or dask-jobqueue's
``worker_extra_args=['--preload', 'consensus_sim.dask_worker']``.  The
warm-up is two short runs, one by one and batched
(:func:`consensus_sim.batch.simulate`, :func:`consensus_sim.vectorised.simulate_many`),
of a generated arena: every kernel a study's runs call is loaded with the
argument types the runs give it.  A preload that fails stops the worker
from starting, with the error in its log.
"""

import time

#: The warm-up runs' steps: past the broadcast-only start, so that robots move.
WARM_UP_STEPS = 40


def warm_up() -> float:
    """Run the warm-up in this process; return its wall time in seconds."""
    started = time.perf_counter()
    from consensus_sim import study_runs                # noqa: F401  (the tasks' code)
    from consensus_sim.batch import simulate
    from consensus_sim.generator import generated_scenario
    from consensus_sim.vectorised import simulate_many

    arenas = [generated_scenario(seed, 0.05) for seed in (0, 1)]
    simulate(arenas[0], 'history_backtrack', steps=WARM_UP_STEPS, early_stop=False)
    simulate_many(arenas, 'history_backtrack', steps=WARM_UP_STEPS, early_stop=False)
    return time.perf_counter() - started


def dask_setup(worker=None) -> None:
    """Dask's preload hook: warm this worker up before it takes tasks."""
    seconds = warm_up()
    if worker is not None:
        import logging
        logging.getLogger('distributed.worker').info(
            'consensus_sim.dask_worker: simulator warmed up in %.2f s', seconds)


__all__ = ['dask_setup', 'warm_up', 'WARM_UP_STEPS']
