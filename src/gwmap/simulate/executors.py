"""Where frames run: in this process, in a local process pool, or on a Dask cluster.

Every executor maps frame indices to A-scan pairs with the same model object,
and :meth:`ForwardModel.frame` depends only on the scenario and the index, so
the bits do not depend on the executor. Results come back in completion
order; the acquisition puts them in frame order.

Ctrl-C reaches the whole process group, workers included. Only this process acts
on it: a worker is born with SIGINT blocked (this process blocks it while it starts
the worker, as multiprocessing's resource tracker does; a mask survives exec) and
its initializer ignores it, so no worker prints a KeyboardInterrupt traceback, not
even while it imports. A Ctrl-C that arrives while a worker starts is held and
raised here once the start is complete; this process then terminates the workers
(their frames are only results, nothing of theirs is on disk) and shuts the pool
down.
"""

from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, ThreadPoolExecutor, wait
from contextlib import contextmanager
from functools import partial
import multiprocessing as mp
from multiprocessing.context import SpawnContext
import os
import signal
import threading

from ..errors import GwmapError

__all__ = ["SerialExecutor", "ProcessExecutor", "DaskExecutor", "make_executor", "default_workers", "quiet_pool"]

_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")


def default_workers() -> int:
    """Cores this process may run on (worker processes by default: one per core)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


def _bounded(pool, fn, items, depth):
    """Results of ``fn(item)`` from ``pool`` in completion order, with at most
    ``depth`` submitted at a time (memory stays flat and an interrupt stops early)."""
    pending = set()
    it = iter(items)
    for item in it:
        pending.add(pool.submit(fn, item))
        if len(pending) >= depth:
            break
    while pending:
        done, pending = wait(pending, return_when=FIRST_COMPLETED)
        for fut in done:
            yield fut.result()
            nxt = next(it, None)
            if nxt is not None:
                pending.add(pool.submit(fn, nxt))


def _frame_pair(model, k):
    return k, model.frame(k)


class SerialExecutor:
    """Frames in this process: one after another, or ``threads`` at a time.

    With ``threads`` > 1 each thread runs whole frames (the full-wave time loop
    releases the GIL), so frames never wait for each other within a step; the
    model's set-up shots, which run one at a time, split their rows over the
    threads instead (:func:`gwmap.simulate.fdtd_kernel.run_leapfrog`).

    Parameters
    ----------
    threads : int  frames run at once
    """

    name = "serial"
    workers = 1

    def __init__(self, threads=1):
        self.threads = max(1, int(threads))

    @property
    def local_cores(self) -> int:
        """Cores this executor may use here (for the model's set-up)."""
        return self.threads

    def map_frames(self, model, frames):
        if self.threads == 1:
            for k in frames:
                yield k, model.frame(k)
            return
        pool = ThreadPoolExecutor(max_workers=self.threads, thread_name_prefix="gwmap-frame")
        try:
            yield from _bounded(pool, partial(_frame_pair, model), frames, 2 * self.threads)
        finally:
            pool.shutdown(wait=True, cancel_futures=True)

    def close(self):
        pass


_MODEL = None


def _init_worker(model):
    # per worker process, set once by the pool's initializer
    global _MODEL
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C (module docstring)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})  # born blocked; now ignored
    _MODEL = model


class _WorkerProcess(mp.get_context("spawn").Process):
    """A spawned worker born with SIGINT blocked (module docstring)."""

    def start(self):
        if not hasattr(signal, "pthread_sigmask") or threading.current_thread() is not threading.main_thread():
            return super().start()  # (only the main thread sets handlers; the initializer still ignores it)
        held = []
        old = signal.signal(signal.SIGINT, lambda signum, frame: held.append(signum))
        try:
            mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
            try:
                super().start()
            finally:
                signal.pthread_sigmask(signal.SIG_SETMASK, mask)  # a Ctrl-C that waited runs the holder
        finally:
            signal.signal(signal.SIGINT, old if old is not None else signal.SIG_DFL)
        if held:
            signal.raise_signal(signal.SIGINT)  # now, with the worker started (and known to _WorkerContext)


class _WorkerContext(SpawnContext):
    """The spawn context with :class:`_WorkerProcess` workers; ``started`` keeps each one,
    also one the pool never registered because a held Ctrl-C ended its start."""

    def __init__(self):
        super().__init__()
        self.started = []

    def Process(self, *args, **kwargs):  # noqa: N802 - the context's factory name
        proc = _WorkerProcess(*args, **kwargs)
        self.started.append(proc)
        return proc


def _terminate(pool, context):
    """Stop the workers now (they ignore Ctrl-C; their frames are discarded)."""
    procs = {id(p): p for p in [*context.started, *(getattr(pool, "_processes", None) or {}).values()]}
    for proc in procs.values():
        try:
            proc.terminate()
        except (OSError, ValueError, AttributeError):  # not started, or already gone
            pass
    for proc in context.started:
        try:
            proc.join(timeout=5)
        except (OSError, ValueError, AssertionError, AttributeError):
            pass


@contextmanager
def quiet_pool(max_workers):
    """A spawn :class:`~concurrent.futures.ProcessPoolExecutor` for any picklable work,
    with the frames' Ctrl-C behaviour (module docstring): its workers ignore SIGINT
    (born with it blocked), and a Ctrl-C in the parent terminates them at once and
    re-raises there, so an interrupt prints no worker traceback and waits for no case."""
    context = _WorkerContext()
    pool = ProcessPoolExecutor(max_workers=int(max_workers), mp_context=context, initializer=_init_worker, initargs=(None,))
    try:
        yield pool
    except KeyboardInterrupt:
        _terminate(pool, context)
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _run_chunk(ks):
    """Frames ``ks`` in this worker, one thread each."""
    if len(ks) == 1:
        return [(ks[0], _MODEL.frame(ks[0]))]
    with ThreadPoolExecutor(max_workers=len(ks)) as pool:
        return list(pool.map(partial(_frame_pair, _MODEL), ks))


class ProcessExecutor:
    """A local pool of worker processes, each running ``threads`` frames at once.

    Numerical libraries in the workers are limited to one thread, so
    ``workers`` x ``threads`` cores are used.
    """

    name = "processes"

    def __init__(self, workers=None, threads=1):
        self.workers = workers or default_workers()
        self.threads = max(1, int(threads))

    @property
    def local_cores(self) -> int:
        """Cores this executor may use here (for the model's set-up)."""
        return self.workers * self.threads

    def map_frames(self, model, frames):
        frames = list(frames)
        if not frames:
            return
        chunks = [frames[i : i + self.threads] for i in range(0, len(frames), self.threads)]
        saved = {v: os.environ.get(v) for v in _THREAD_VARS}
        os.environ.update({v: "1" for v in _THREAD_VARS})
        context = _WorkerContext()
        try:
            pool = ProcessPoolExecutor(
                max_workers=min(self.workers, len(chunks)),
                mp_context=context,
                initializer=_init_worker,
                initargs=(model,),
            )
        finally:
            for v, val in saved.items():
                if val is None:
                    os.environ.pop(v, None)
                else:
                    os.environ[v] = val
        try:
            for done in _bounded(pool, _run_chunk, chunks, 2 * self.workers):
                yield from done
        except (KeyboardInterrupt, GeneratorExit):  # Ctrl-C here or in the consumer (which closes us)
            _terminate(pool, context)
            raise
        finally:
            pool.shutdown(wait=True, cancel_futures=True)

    def close(self):
        pass


class DaskExecutor:
    """Frames on a Dask distributed cluster (the ``cluster`` extra).

    Parameters
    ----------
    address : str  scheduler address, e.g. ``tcp://host:8786``
    """

    name = "dask"
    threads = 1

    def __init__(self, address):
        try:
            from distributed import Client
        except ImportError:
            raise GwmapError("--cluster needs dask distributed: pip install 'gwmap[cluster]'") from None
        try:
            self.client = Client(address, timeout="10s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise GwmapError(f"cannot reach the Dask scheduler at {address} ({exc}); check --cluster") from None

    def map_frames(self, model, frames):
        from distributed import as_completed

        frames = list(frames)
        if not frames:
            return
        remote = self.client.scatter(model, broadcast=True)
        futures = [self.client.submit(_frame_pair, remote, k, pure=False) for k in frames]
        for fut in as_completed(futures):
            yield fut.result()

    @property
    def local_cores(self) -> int:
        """Cores of this machine (the model is set up here, then shipped)."""
        return default_workers()

    def close(self):
        self.client.close()


def make_executor(workers=None, cluster=None, threads=None, model=None):
    """Executor for the CLI options ``--workers`` / ``--threads`` / ``--cluster``.

    With neither given, the faster layout for the model (benchmarks/bench_executors.py,
    2 cores): one process with a thread per core for a model whose frames release
    the GIL (``fdtd``: 137 s for `gwmap simulate paper` against 142 s with two
    processes, which pay for spawning and a copy of the model each), else one
    single-threaded process per core.

    Parameters
    ----------
    workers, threads : int or None  worker processes, frames at once in each
    cluster : str or None  Dask scheduler address
    model : str or None  the scenario's ``simulation.model``, for the default layout
    """
    if cluster:
        if threads is not None:
            raise GwmapError("--threads applies to local workers; a Dask cluster sets its own (dask worker --nthreads)")
        return DaskExecutor(cluster)
    if workers is not None and workers < 1:
        raise GwmapError(f"--workers={workers} must be at least 1")
    if threads is not None and threads < 1:
        raise GwmapError(f"--threads={threads} must be at least 1")
    if workers is None and threads is None and model is not None:
        from .registry import get_model

        if get_model(model).threaded_frames:
            workers, threads = 1, default_workers()
    threads = threads or 1
    if workers is None:
        workers = max(1, default_workers() // threads)
    if workers == 1:
        return SerialExecutor(threads)
    return ProcessExecutor(workers, threads)
