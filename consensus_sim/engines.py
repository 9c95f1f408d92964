"""
Where a study's runs execute: a local process pool, or a Dask cluster.

An engine maps a function over items and yields ``(index, result)`` pairs as
they complete, in any order; an item that keeps killing the process that runs
it yields a :class:`Lost` instead of a result, so a study ends with a failure
row for it rather than hanging or breaking.  Items go out in tasks of
``batch`` items (one task, one round trip), which keeps the per-task cost low
when items are short.  Results come back to the caller, which alone writes
them; an engine may run an item more than once (after a worker died), never
return it twice.

:class:`LocalEngine` (the default, nothing to set up): ``jobs`` processes of
:class:`concurrent.futures.ProcessPoolExecutor`, or this process for one job.
When a worker process dies (killed, out of memory, crashed) the pool breaks;
the engine keeps what finished, reruns the tasks that were in flight one at a
time in a pool of their own, so that a task that kills its process is found
and the others finish, retries such a task ``allowed_failures`` times, and
goes on with the rest in a new pool.

:class:`DaskEngine`: the tasks go to a Dask cluster (``dask.distributed``) at
a scheduler address (``tcp://HOST:8786``) or a scheduler file; any cluster
Dask can make serves, a ``LocalCluster``, ``dask scheduler`` and ``dask
worker`` started by hand, or a batch system's through ``dask-jobqueue``.  The
scheduler reruns the tasks a dead worker held; a task on which
``distributed.scheduler.allowed-failures`` + 1 workers died (3 + 1 by
default) comes back as ``KilledWorker``.  The engine then reruns a task of
several items one item per task, and gives an item that kills its workers
again ``retries`` more chances, each time alone (one such item in flight at a
time), before it yields :class:`Lost`: Dask also blames the tasks that shared
a dying worker, or whose results were still on it, and a bystander alone
finishes.  Results are fetched as each task completes, so few are held on
the workers.
Dask is an optional extra (``pip install 'consensus_agent[cluster]'``),
imported only here, when a cluster is asked for.
"""

from concurrent.futures import as_completed, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
import os
from pathlib import Path
from typing import Any, Callable, Dict, Iterator, List, Optional, Sequence, Tuple
import uuid

#: The environment variable Dask reads for a scheduler address.
SCHEDULER_ENV = 'DASK_SCHEDULER_ADDRESS'
#: ``--scheduler`` value that means the local pool whatever the environment says.
LOCAL = 'local'
#: The optional extra that brings Dask.
EXTRA = 'cluster'
MISSING_DASK = ("a Dask cluster needs Dask's distributed package, an optional extra of this "
                "package: pip install 'consensus_agent[cluster]' (or pip install "
                "'dask[distributed]')")

Result = Tuple[int, Any]


class EngineError(RuntimeError):
    """An engine that cannot run (no Dask, no scheduler there, a task that cannot start)."""


class Lost:
    """The result of an item that gave none: ``reason`` says why."""

    def __init__(self, reason: str):
        self.reason = reason

    def __repr__(self) -> str:
        """Return the reason in a repr."""
        return f'Lost({self.reason!r})'


class Batchable:
    """
    A function of one item that has a faster way through several: ``many(items)``.

    Engines call ``many`` on each task of several items (:func:`apply_all`) and
    ``one`` where an item runs alone; both must give the same results.  Picklable
    when ``one`` and ``many`` are module-level functions.
    """

    def __init__(self, one: Callable, many: Callable):
        self.one = one
        self.many = many

    def __call__(self, item):
        """Return ``one(item)``."""
        return self.one(item)


def apply_all(fn: Callable, items: Sequence) -> List:
    """Return ``[fn(item) for item in items]``: one engine task (``fn.many`` where it has one)."""
    if isinstance(fn, Batchable) and len(items) > 1:
        return list(fn.many(list(items)))
    return [fn(item) for item in items]


def chunks(count: int, batch: int) -> List[List[int]]:
    """Return the indices 0..count-1 in consecutive groups of at most ``batch``."""
    batch = max(1, int(batch))
    return [list(range(k, min(k + batch, count))) for k in range(0, count, batch)]


class Engine:
    """What every engine offers: see the module docstring."""

    name = 'engine'

    @property
    def workers(self) -> int:
        """Return how many items can run at once (at least 1)."""
        return 1

    def describe(self) -> str:
        """Return a short text for reports: where the runs ran."""
        return self.name

    def imap_unordered(self, fn: Callable, items: Sequence,
                       batch: int = 1) -> Iterator[Result]:
        """Yield ``(index, fn(items[index]))`` or ``(index, Lost)`` as items complete."""
        raise NotImplementedError

    def close(self) -> None:
        """Release what the engine holds."""

    def __enter__(self) -> 'Engine':
        """Return the engine."""
        return self

    def __exit__(self, *exc) -> None:
        """Close the engine."""
        self.close()


class LocalEngine(Engine):
    """``jobs`` local processes (this process for one); see the module docstring."""

    name = 'local'

    def __init__(self, jobs: int = 1, allowed_failures: int = 3):
        self.jobs = max(1, int(jobs))
        self.allowed_failures = max(0, int(allowed_failures))

    @property
    def workers(self) -> int:
        """Return the number of processes."""
        return self.jobs

    def describe(self) -> str:
        """Return e.g. 'a local pool of 2 processes'."""
        if self.jobs == 1:
            return 'this process'
        return f'a local pool of {self.jobs} processes'

    def imap_unordered(self, fn: Callable, items: Sequence,
                       batch: int = 1) -> Iterator[Result]:
        """Yield results as they complete (see :class:`Engine`)."""
        groups = chunks(len(items), batch)
        if self.jobs == 1:
            for group in groups:
                yield from zip(group, apply_all(fn, [items[i] for i in group]))
            return
        pending = list(range(len(groups)))      # group ids, in submission order
        while pending:
            broken = yield from self._pool_round(fn, items, groups, pending)
            if not broken:
                return
            # The pool dispatches in submission order, so the groups that were
            # running are among the first unfinished ones: rerun those alone.
            for g in pending[:2 * self.jobs + 1]:
                yield from self._isolated(fn, items, groups[g])
                pending.remove(g)

    def _pool_round(self, fn, items, groups, pending):
        """Run the pending groups in one pool; remove the finished; return True if it broke."""
        pool = ProcessPoolExecutor(max_workers=self.jobs)
        broken = False
        try:
            futures = {pool.submit(apply_all, fn, [items[i] for i in groups[g]]): g
                       for g in pending}
            for future in as_completed(futures):
                try:
                    results = future.result()
                except BrokenProcessPool:
                    broken = True
                    break
                g = futures[future]
                pending.remove(g)
                yield from zip(groups[g], results)
            if broken:      # keep what finished before the pool broke
                for future, g in futures.items():
                    if g in pending and future.done() and not future.cancelled() \
                            and future.exception() is None:
                        pending.remove(g)
                        yield from zip(groups[g], future.result())
        finally:
            pool.shutdown(wait=not broken and not pending, cancel_futures=True)
        return broken

    def _isolated(self, fn, items, group: List[int]) -> Iterator[Result]:
        """Run one group in a pool of its own; split it, and retry an item that kills it."""
        results = self._alone(fn, [items[i] for i in group])
        if results is not None:
            yield from zip(group, results)
            return
        for i in group:
            runs = 1 if len(group) == 1 else 0      # a group of one has run once already
            while runs <= self.allowed_failures:
                runs += 1
                results = self._alone(fn, [items[i]])
                if results is not None:
                    yield i, results[0]
                    break
            else:
                yield i, Lost(f'the worker process died (killed, out of memory or crashed) '
                              f'each of the {runs} times it ran this')

    @staticmethod
    def _alone(fn, chunk) -> Optional[List]:
        pool = ProcessPoolExecutor(max_workers=1)
        try:
            return pool.submit(apply_all, fn, chunk).result()
        except BrokenProcessPool:
            return None
        finally:
            pool.shutdown(wait=True)


def import_distributed():
    """Return the ``distributed`` module, or raise :class:`EngineError` naming the extra."""
    try:
        import distributed
    except ImportError:
        raise EngineError(MISSING_DASK) from None
    return distributed


class DaskEngine(Engine):
    """
    A Dask cluster at ``address`` (``tcp://HOST:PORT`` or a scheduler file), or ``client``.

    ``retries``: how many more times an item alone in its task may come back
    ``KilledWorker`` before it is :class:`Lost`.
    """

    name = 'dask'

    def __init__(self, address: Optional[str] = None, client=None, timeout_s: float = 20.0,
                 retries: int = 1):
        distributed = import_distributed()
        self._distributed = distributed
        self.retries = max(0, int(retries))
        self._own = client is None
        if client is None:
            if not address:
                raise EngineError('a Dask cluster needs a scheduler address, e.g. '
                                  'tcp://HOST:8786, or a scheduler file')
            try:
                if Path(address).is_file():
                    client = distributed.Client(scheduler_file=address,
                                                timeout=f'{timeout_s}s',
                                                set_as_default=False)
                else:
                    client = distributed.Client(address, timeout=f'{timeout_s}s',
                                                set_as_default=False)
            except (OSError, TimeoutError, ValueError) as exc:
                raise EngineError(f'cannot reach the Dask scheduler at {address}: '
                                  f'{type(exc).__name__}: {exc}') from None
        self.client = client
        self.address = client.scheduler.address

    @property
    def workers(self) -> int:
        """Return the threads of the cluster's workers now (at least 1)."""
        return max(1, sum(self.client.nthreads().values()))

    def describe(self) -> str:
        """Return e.g. 'a Dask cluster of 2 worker threads at tcp://...'."""
        nthreads = self.client.nthreads()
        workers, threads = len(nthreads), sum(nthreads.values())
        return (f'a Dask cluster ({workers} worker{"s" if workers != 1 else ""}, {threads} '
                f'thread{"s" if threads != 1 else ""}) at {self.address}')

    def imap_unordered(self, fn: Callable, items: Sequence,
                       batch: int = 1) -> Iterator[Result]:
        """Yield results as they complete (see :class:`Engine`)."""
        distributed = self._distributed
        client = self.client
        token = uuid.uuid4().hex[:8]
        meta: Dict[str, Tuple[List[int], int]] = {}
        suspects: List[Tuple[int, int]] = []    # (item, strikes): to run alone, one at a time
        alone: List[str] = []           # the key of the suspect in flight

        def submit(group: List[int], strikes: int):
            key = f'consensus-run-{token}-{group[0]}x{len(group)}-{strikes}'
            new = client.submit(apply_all, fn, [items[i] for i in group], key=key, pure=False)
            meta[new.key] = (group, strikes)
            waiting.add(new)
            return new

        groups = chunks(len(items), batch)
        futures = client.map(apply_all, [fn] * len(groups),
                             [[items[i] for i in g] for g in groups],
                             key=[f'consensus-run-{token}-{g[0]}x{len(g)}-0' for g in groups],
                             pure=False)
        meta.update((f.key, (g, 0)) for f, g in zip(futures, groups))
        # Results are fetched one future at a time, not with as_completed's
        # with_results: a result lost with its worker before it was fetched is
        # computed again, and if that ends in KilledWorker, with_results never
        # yields the future (the fetch raises inside as_completed).
        waiting = distributed.as_completed(futures, loop=client.loop)
        del futures
        try:
            for future in waiting:
                group, strikes = meta.pop(future.key)
                if future.key in alone:
                    alone.remove(future.key)
                results = self._results(future)
                if results is not None:
                    future.release()
                    yield from zip(group, results)
                else:
                    future.release()
                    if len(group) > 1:              # find the one that kills: one per task
                        for i in group:
                            submit([i], 0)
                    elif strikes < self.retries:    # alone this time, so no bystander is hit
                        suspects.append((group[0], strikes + 1))
                    else:
                        yield group[0], Lost(
                            f'every Dask worker that ran it died, {strikes + 1} times over the '
                            'scheduler allowed-failures (KilledWorker), the last time alone')
                if suspects and not alone:
                    item, strikes = suspects.pop(0)
                    alone.append(submit([item], strikes).key)
        finally:
            left = list(waiting.futures)
            if left:
                client.cancel(left)

    def _results(self, future) -> Optional[List]:
        """Return the results of a done ``future``, None for KilledWorker; else raise."""
        exc: Optional[BaseException] = None
        if future.status == 'error':
            exc = future.exception()
        elif future.status != 'cancelled':
            try:        # 'lost' (its worker died before the fetch): computed again, waited for
                return future.result()
            except Exception as lost:     # noqa: B902 - judged below, as an error
                exc = lost
        if not isinstance(exc, self._distributed.KilledWorker):
            raise EngineError(f'a task failed on the Dask cluster ({future.status}): '
                              f'{type(exc).__name__}: {exc}')
        return None

    def close(self) -> None:
        """Close the client if this engine made it."""
        if self._own:
            self.client.close()


def scheduler_from(option: Optional[str]) -> Optional[str]:
    """
    Return the Dask scheduler to use: ``option``, else ``$DASK_SCHEDULER_ADDRESS``, else None.

    ``option`` ``local`` means the local pool whatever the environment says.
    """
    if option is not None:
        return None if option.strip().lower() == LOCAL else option.strip()
    value = os.environ.get(SCHEDULER_ENV, '').strip()
    return value or None


def make_engine(scheduler: Optional[str] = None, jobs: int = 1) -> Engine:
    """Return a :class:`DaskEngine` for a scheduler address or file, else a local pool."""
    if scheduler:
        return DaskEngine(scheduler)
    return LocalEngine(jobs)


__all__ = ['apply_all', 'Batchable', 'chunks', 'DaskEngine', 'Engine', 'EngineError',
           'import_distributed', 'LocalEngine', 'LOCAL', 'Lost', 'make_engine', 'MISSING_DASK',
           'SCHEDULER_ENV', 'scheduler_from']
