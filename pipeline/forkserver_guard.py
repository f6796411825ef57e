"""Imported by the fork server of the worker pools only (the first of
:data:`pipeline.parallel.WORKER_PRELOAD`): the server dies with the run that started it.

The standard fork server exits once every holder of its "alive" pipe has closed it, and its
workers hold it too; a worker's watchdog notices the run's death, but a run killed by SIGKILL
stays a zombie until its own parent reaps it, and a parent that first reads the run's output to
its end (``subprocess.run``) would then wait for ever on the server and the workers, which still
hold that output. On Linux the kernel sends the server SIGKILL when the run dies
(``prctl(PR_SET_PDEATHSIG)``), and each worker (pipeline.parallel._init_worker) SIGKILL when the
server dies.
"""
from __future__ import annotations

import os
import signal
import sys


def _die_with_parent() -> None:
    if not sys.platform.startswith("linux"):
        return
    parent = os.getppid()
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL))  # 1 = PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:  # the run died before the kernel was told
        os._exit(1)


_die_with_parent()
