"""``helicosim`` (the console script) and ``python -m helicosim``.

``helicosim --version`` is answered from the package's version string alone, without the
command line's parser and the harness behind it (the same line argparse's ``--version``
prints); every other command goes to :func:`helicosim.app.main`. A Ctrl-C that no command
handles (one while the program starts up) ends it with exit code 130 and one line; output
into a pipe whose reader has left (``| head``) ends it quietly with 141, as SIGPIPE would;
output onto a full device, with one line and exit code 1.

The commands run OpenBLAS (NumPy's and SciPy's linear algebra) on one thread unless
``OPENBLAS_NUM_THREADS`` says otherwise: the harness's arithmetic is element-wise, its
parallel work is one process per core (sweeps, suites), and starting a BLAS thread per core
costs every command about 0.1 s of CPU at its ``import numpy``. The figures do not depend on
it (the shipped calibration is reproduced bit for bit either way). A command's cyclic garbage
collector runs at higher thresholds than CPython's (:data:`GC_THRESHOLDS`): its objects
are freed by their reference counts, and most live as long as the process. When the
command is the process's own (the console script, ``python -m helicosim``), what it made is
frozen as it returns, so that the interpreter's shutdown does not walk it again
(:func:`_end_of_process`).

They also run OpenBLAS's SkylakeX kernels on every x86-64 CPU with the AVX-512 subsets those
use, unless ``OPENBLAS_CORETYPE`` says otherwise. OpenBLAS picks its kernels by CPU model
(SkylakeX or a successor on Intel's AVX-512 CPUs, Haswell on AMD's, Zen 4 included), and
they round differently in the last bits. The trust-region steps of a calibration follow them, and an
ill-conditioned fit ends elsewhere: the shipped calibration (fitted with SkylakeX) gave
another parameter set with Haswell's kernels from the same seed. Elsewhere (no AVX-512, other
architectures) OpenBLAS keeps its own choice, and a calibration may then end at another set.
"""

from __future__ import annotations

import errno
import gc
import os
import sys

#: the cyclic garbage collector's thresholds in a command (generations 0, 1, 2)
GC_THRESHOLDS = (100_000, 50, 100)
#: OpenBLAS threads of a command (set before NumPy loads; an environment's value is kept)
BLAS_THREADS = "1"
#: OpenBLAS's kernels where the CPU runs them (set before NumPy loads; as above)
BLAS_KERNEL = "SkylakeX"
#: the CPU flags (Linux /proc/cpuinfo names) that OpenBLAS's SkylakeX kernels need
BLAS_KERNEL_FLAGS = frozenset({"avx512f", "avx512cd", "avx512bw", "avx512dq", "avx512vl"})


def cpu_flags(cpuinfo: str = "/proc/cpuinfo") -> frozenset[str]:
    """The first processor's flags (empty where there is no such file: not Linux)."""
    try:
        with open(cpuinfo) as f:
            for line in f:
                if line.startswith("flags"):
                    return frozenset(line.partition(":")[2].split())
    except OSError:
        pass
    return frozenset()


def blas_kernel(flags: frozenset[str]) -> str | None:
    """The OpenBLAS kernels a command asks for on a CPU with ``flags`` (None: OpenBLAS's own)."""
    return BLAS_KERNEL if BLAS_KERNEL_FLAGS <= flags else None


def main(argv: list[str] | None = None) -> int:
    try:
        code = _command(sys.argv[1:] if argv is None else argv)
        sys.stdout.flush()  # a reader that left is seen here, not in the interpreter's exit
        if argv is None:  # the process's own command line: it ends now
            _end_of_process()
        return code
    except KeyboardInterrupt:  # Ctrl-C where no command handles it (while it starts up)
        print("helicosim: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader of the output left (``helicosim scenarios | head``)
        _drop_stdout()
        return 128 + 13  # as a process the shell sees ended by SIGPIPE
    except OSError as exc:  # the output's own device is full (``> /dev/full``); the commands
        if exc.errno not in (errno.ENOSPC, errno.EDQUOT):  # name every file they write themselves
            raise
        _drop_stdout()
        print(f"helicosim: error: cannot write the output: {exc.strerror}", file=sys.stderr)
        return 1


def _command(args: list[str]) -> int:
    if args == ["--version"]:
        from helicosim import __version__  # noqa: PLC0415 (lazy: start-up)

        print(f"helicosim {__version__}")
        return 0
    os.environ.setdefault("OPENBLAS_NUM_THREADS", BLAS_THREADS)
    if "OPENBLAS_CORETYPE" not in os.environ:
        kernel = blas_kernel(cpu_flags())
        if kernel is not None:
            os.environ["OPENBLAS_CORETYPE"] = kernel
    # a command is one short process whose objects mostly live as long as it does (modules,
    # the system, the record's arrays are freed by their reference counts): the cyclic
    # collector runs less often (CPython's default 700 objects: a sweep's parent ran 370
    # collections, 0.12 s)
    gc.set_threshold(*GC_THRESHOLDS)
    from helicosim.app import main as app_main  # noqa: PLC0415 (lazy: start-up)

    return app_main(args)


def _end_of_process() -> None:
    """Leave the objects the command made to the end of the process: the interpreter's
    shutdown runs full cyclic collections over every object (0.2 to 0.3 s of CPU once pandas
    and matplotlib are loaded, 0.05 s with them frozen, measured). Frozen objects are still
    freed by their reference counts and ``atexit`` handlers still run; only cyclic garbage is
    left unfinalized, and none of it holds output: every file a command writes is closed
    before it returns. Not done for ``main(argv)`` called in a longer-lived process (tests)."""
    gc.freeze()


def _drop_stdout() -> None:
    """Send what is left of the output nowhere: Python's flush at exit finds nothing to fail."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())


if __name__ == "__main__":
    sys.exit(main())
