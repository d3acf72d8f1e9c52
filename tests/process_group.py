"""Ctrl-C as a terminal sends it: SIGINT to a child's whole process group (POSIX)."""

import os
import signal


def interrupt_group(p, timeout=60):
    """SIGINT to the process group of ``p`` (started with ``start_new_session=True``),
    then its (stdout, stderr); a group that outlives ``timeout`` [s] is killed."""
    try:
        os.killpg(p.pid, signal.SIGINT)
        return p.communicate(timeout=timeout)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
