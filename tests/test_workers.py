"""Local worker processes: they run work from a clean process, and die with the
command that started them, however it ends."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import warnings

import pytest

from vscreen.pipeline.workers import process_pool

# a command whose pool of two workers is busy (one) and idle (the other): it prints
# their pids, then waits
COMMAND = """
import os, time
from vscreen.pipeline.workers import process_pool
with process_pool(2) as pool:
    pool.submit(time.sleep, 600)
    pool.submit(os.getpid).result()
    while len(pool._processes) < 2:
        pool.submit(time.sleep, 0.2).result()
    print(*pool._processes, flush=True)
    time.sleep(600)
"""


def _gone(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/status") as f:
            # a zombie is dead (a container's init may not reap it at once)
            return any(line.split()[:2] == ["State:", "Z"] for line in f)
    except FileNotFoundError:
        return True


def test_a_pool_runs_work_without_forking_a_threaded_process():
    """A pool started from a process whose threads run (BLAS, numba, a progress
    bar's) gives answers, and without Python's warning that forking such a process
    may deadlock the child (3.12+). Python 3.14 starts workers from a fork server on
    Linux: the workers' parent is then that server, not this process (they took it
    for their parent's death and exited, and every pool broke)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        with process_pool(2) as pool:
            assert pool._mp_context.get_start_method() in ("forkserver", "spawn")
            pids = {f.result() for f in [pool.submit(os.getpid) for _ in range(8)]}
            assert sum(pool.map(abs, range(-50, 0))) == 1275
    assert pids and os.getpid() not in pids


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_workers_die_with_the_command_that_started_them():
    """SIGKILL to the command (the OOM killer, a closed terminal): its workers, busy
    or idle, are gone within seconds, not left waiting on their queue for ever."""
    proc = subprocess.Popen([sys.executable, "-c", COMMAND], stdout=subprocess.PIPE, text=True)
    try:
        pids = [int(p) for p in proc.stdout.readline().split()]
        assert len(pids) == 2
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        deadline = time.monotonic() + 10.0
        while not all(map(_gone, pids)) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert all(map(_gone, pids)), [p for p in pids if not _gone(p)]
    finally:
        proc.kill()
