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
    """Frames one after another in this process."""

    name = "serial"

    def map_frames(self, model, frames):
        for k in frames:
            yield k, model.frame(k)

    def close(self):
        pass


_MODEL = None


def _init_worker(model):
    global _MODEL
    _MODEL = model


def _run_frame(k):
    return k, _MODEL.frame(k)


class ProcessExecutor:
    """A local pool of worker processes, one single-threaded frame each.

    Numerical libraries in the workers are limited to one thread so that
    ``workers`` processes use ``workers`` cores.
    """

    name = "processes"

    def __init__(self, workers=None):
        self.workers = workers or default_workers()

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
                initargs=(model,),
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

    def close(self):
        self.client.close()


def _frame_of(model, k):
    return k, model.frame(k)


def make_executor(workers=None, cluster=None):
    """Executor for the CLI options ``--workers`` / ``--cluster``."""
    if cluster:
        return DaskExecutor(cluster)
    if workers is not None and workers < 1:
        raise GwmapError(f"--workers={workers} must be at least 1")
    if workers == 1:
        return SerialExecutor()
    return ProcessExecutor(workers)
