"""Where frames run: in this process, in a local process pool, or on a Dask cluster.

Every executor maps frame indices to A-scan pairs with the same model object,
and :meth:`ForwardModel.frame` depends only on the scenario and the index, so
the bits do not depend on the executor. Results come back in completion
order; the acquisition puts them in frame order.
"""

from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
import multiprocessing as mp
import os

from ..errors import GwmapError

__all__ = ["SerialExecutor", "ProcessExecutor", "DaskExecutor", "make_executor", "default_workers"]

_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")


def default_workers() -> int:
    """Worker processes by default: one per core (each runs one single-threaded frame)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


class SerialExecutor:
    """Frames one after another in this process.

    Parameters
    ----------
    threads : int  threads of each frame's full-wave time loop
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
        for k in frames:
            yield k, model.frame(k, self.threads)

    def close(self):
        pass


_MODEL = None
_THREADS = 1


def _init_worker(model, threads=1):
    # per worker process, set once by the pool's initializer
    global _MODEL, _THREADS
    _MODEL = model
    _THREADS = threads


def _run_frame(k):
    return k, _MODEL.frame(k, _THREADS)


class ProcessExecutor:
    """A local pool of worker processes, one frame each at a time.

    Each frame's time loop runs on ``threads`` threads; numerical libraries in
    the workers are limited to one thread, so ``workers`` x ``threads`` cores
    are used.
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
        saved = {v: os.environ.get(v) for v in _THREAD_VARS}
        os.environ.update({v: "1" for v in _THREAD_VARS})
        try:
            pool = ProcessPoolExecutor(
                max_workers=min(self.workers, len(frames)),
                mp_context=mp.get_context("spawn"),
                initializer=_init_worker,
                initargs=(model, self.threads),
            )
        finally:
            for v, val in saved.items():
                if val is None:
                    os.environ.pop(v, None)
                else:
                    os.environ[v] = val
        try:
            pending = set()
            it = iter(frames)
            # a bounded queue keeps memory flat and lets an interrupt stop early
            for k in it:
                pending.add(pool.submit(_run_frame, k))
                if len(pending) >= 2 * self.workers:
                    break
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    yield fut.result()
                    nxt = next(it, None)
                    if nxt is not None:
                        pending.add(pool.submit(_run_frame, nxt))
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
        futures = [self.client.submit(_frame_of, remote, k, pure=False) for k in frames]
        for fut in as_completed(futures):
            yield fut.result()

    @property
    def local_cores(self) -> int:
        """Cores of this machine (the model is set up here, then shipped)."""
        return default_workers()

    def close(self):
        self.client.close()


def _frame_of(model, k):
    return k, model.frame(k)


def make_executor(workers=None, cluster=None, threads=None):
    """Executor for the CLI options ``--workers`` / ``--threads`` / ``--cluster``.

    The default is one single-threaded worker process per core: on 2 cores it
    is the faster layout (benchmarks/bench_executors.py), and a worker whose
    threads meet at a barrier every step slows down badly when another
    program takes a core, while independent processes do not.
    """
    if cluster:
        return DaskExecutor(cluster)
    if workers is not None and workers < 1:
        raise GwmapError(f"--workers={workers} must be at least 1")
    if threads is not None and threads < 1:
        raise GwmapError(f"--threads={threads} must be at least 1")
    threads = threads or 1
    if workers is None:
        workers = max(1, default_workers() // threads)
    if workers == 1:
        return SerialExecutor(threads)
    return ProcessExecutor(workers, threads)
