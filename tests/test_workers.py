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


# a command whose pool has 20 cases of 3 s queued for its two workers
QUEUED = """
import time
from vscreen.pipeline.workers import process_pool
with process_pool(2) as pool:
    futures = [pool.submit(time.sleep, 3.0) for _ in range(20)]
    print("running", flush=True)
    for f in futures:
        f.result()
"""


def _interruptible(args: list[str], **kw) -> subprocess.Popen:
    # a test run in a background job inherits SIGINT ignored: give the child the default
    return subprocess.Popen(
        args,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        **kw,
    )


@pytest.mark.skipif(os.name == "nt", reason="SIGINT to a child process")
def test_an_interrupted_pool_stops_at_once_not_after_its_queued_work():
    """Ctrl-C: the pool ends its workers and drops the queued cases, where it went on
    with all of them first (here 30 s; ``vscreen validate`` on the twin 11 s)."""
    proc = _interruptible([sys.executable, "-c", QUEUED], stdout=subprocess.PIPE)
    try:
        assert proc.stdout.readline().strip() == "running"
        time.sleep(0.5)
        start = time.monotonic()
        proc.send_signal(signal.SIGINT)
        proc.wait(40)
        assert time.monotonic() - start < 2.5  # less than one running case
        assert proc.returncode != 0
    finally:
        proc.kill()


@pytest.mark.skipif(os.name == "nt", reason="signals to a child process")
@pytest.mark.parametrize(
    ("sig", "rc", "said"),
    [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated (SIGTERM)")],
)
def test_ctrl_c_or_sigterm_is_one_line_and_leaves_no_file(tmp_path, sig, rc, said):
    """Ctrl-C, or SIGTERM (a batch job cancelled, ``docker stop``, ``timeout``), while
    ``simulate -o`` streams its file: SIGTERM left its temporary file (54 MB after
    6 s), Ctrl-C crashed it (SIGSEGV) or was lost and the file written."""
    out = tmp_path / "run.h5"
    vscreen = [sys.executable, "-m", "vscreen.cli.main"]
    proc = _interruptible(
        [*vscreen, "simulate", "--t-nominal", "600", "-o", str(out)],
        stderr=subprocess.PIPE,
        cwd=tmp_path,
    )
    try:
        # after "compiling the simulator, once" where the kernel cache is empty
        while not (line := proc.stderr.readline()).startswith("simulating:"):
            assert line, "the command ended before simulating"
        time.sleep(1.0)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == rc
    lines = [ln for ln in err.splitlines() if ln.strip() and ln.strip() != "simulate"]
    assert lines == [
        f"{said}: a file being written is left as it was (each is replaced only when complete)"
    ], err
    assert list(tmp_path.iterdir()) == []


def test_an_interrupt_inside_an_hdf5_callback_is_raised_after_it(tmp_path):
    """HDF5 writes a store through a Python file object; an interrupt raised in its
    methods unwinds through HDF5's C code, which crashed (exit 139) or lost it."""
    from vscreen.pipeline import h5store
    from vscreen.pipeline.interrupts import interrupts_outside_callbacks

    class Interrupting:
        def write(self, data):
            signal.raise_signal(signal.SIGINT)  # Ctrl-C while HDF5 calls back
            return len(data)

    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    guard = h5store._SpaceGuard(tmp_path / "f.h5", "w+b")
    real, guard._file = guard._file, Interrupting()
    try:
        with interrupts_outside_callbacks():
            assert guard.write(b"abc") == 3  # the callback completes
            with pytest.raises(KeyboardInterrupt):
                time.sleep(2.0)  # and the interrupt follows, outside it
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        guard._file = real
        guard.close()
        signal.signal(signal.SIGINT, previous)
