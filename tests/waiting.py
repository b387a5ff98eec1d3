"""Waiting for evidence, not for time: the signal tests wait until a child shows progress
(a file, a record, CPU time it consumed) and never assert how long anything took, so they
hold on a loaded machine. ``PATIENCE`` only ends a wait that would never succeed.

A child started with :func:`popen` never outlives its test: one still running when the test
ends (a failed assertion, a wait that ran out of patience) is killed with every process it
started (conftest's autouse fixture calls :func:`reap`)."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

#: how long a test waits for evidence that a child got somewhere (not a bound on its speed) [s]
PATIENCE = float(os.environ.get("HELICOSIM_TEST_PATIENCE", "900"))

_STARTED: list[subprocess.Popen] = []  # by popen, in this test


def wait_for(what: str, condition, proc=None, patience: float = PATIENCE) -> None:
    """Wait until ``condition()`` holds; a child ``proc`` that exits meanwhile fails the test."""
    deadline = time.monotonic() + patience
    while not condition():
        if proc is not None and proc.poll() is not None:
            _, err = proc.communicate()
            pytest.fail(f"the child exited ({proc.returncode}) before {what}: {(err or '')[-2000:]}")
        if time.monotonic() > deadline:
            pytest.fail(f"no sign of {what} after {patience:g} s")
        time.sleep(0.05)


def cpu_seconds(pid: int) -> float:
    """User + system CPU time a process has consumed [s] (Linux /proc); 0 once it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def alive(pid: int) -> bool:
    """Whether a process exists and is not a zombie."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def children(pid: int) -> list[int]:
    """The live child processes of ``pid`` (Linux /proc)."""
    out = []
    for stat_file in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat_file.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            out.append(int(stat_file.parent.name))
    return out


def descendants(pid: int) -> list[int]:
    """The live processes ``pid`` started, and those they started (Linux /proc)."""
    out, todo = [], [pid]
    while todo:
        kids = children(todo.pop())
        out += kids
        todo += kids
    return out


def popen(args: list[str], **kwargs) -> subprocess.Popen:
    """``subprocess.Popen(args, **kwargs)``, killed when the test ends if still running."""
    proc = subprocess.Popen(args, **kwargs)
    _STARTED.append(proc)
    return proc


def kill(proc: subprocess.Popen) -> None:
    """SIGKILL to ``proc`` and to every process under it (found before, so none is re-parented
    unseen), then reap it."""
    for pid in [*descendants(proc.pid), proc.pid]:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    proc.communicate()


def finish(proc: subprocess.Popen, patience: float = PATIENCE) -> tuple[str, str]:
    """``proc.communicate()``: (stdout, stderr). A child still running after ``patience`` is
    killed with its descendants and fails the test."""
    try:
        return proc.communicate(timeout=patience)
    except subprocess.TimeoutExpired:
        kill(proc)
        pytest.fail(f"the child (pid {proc.pid}) did not end within {patience:g} s: killed")


def reap() -> list[int]:
    """Kill every child :func:`popen` started that is still running; their process ids."""
    running = [p for p in _STARTED if p.poll() is None]
    _STARTED.clear()
    for proc in running:
        kill(proc)
    return [p.pid for p in running]
