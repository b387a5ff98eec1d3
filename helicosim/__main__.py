"""``helicosim`` (the console script) and ``python -m helicosim``.

``helicosim --version`` is answered from the package's version string alone, without the
command line's parser and the harness behind it (the same line argparse's ``--version``
prints); every other command goes to :func:`helicosim.app.main`. A Ctrl-C that no command
handles (one while the program starts up) ends it with exit code 130 and one line.

The commands run OpenBLAS (NumPy's and SciPy's linear algebra) on one thread unless
``OPENBLAS_NUM_THREADS`` says otherwise: the harness's arithmetic is element-wise, its
parallel work is one process per core (sweeps, suites), and starting a BLAS thread per core
costs every command about 0.1 s of CPU at its ``import numpy``. The figures do not depend on
it (the shipped calibration is reproduced bit for bit either way).
"""

from __future__ import annotations

import os
import sys

#: OpenBLAS threads of a command (set before NumPy loads; an environment's value is kept)
BLAS_THREADS = "1"


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if args == ["--version"]:
        from helicosim import __version__  # noqa: PLC0415 (lazy: start-up)

        print(f"helicosim {__version__}")
        return 0
    os.environ.setdefault("OPENBLAS_NUM_THREADS", BLAS_THREADS)
    try:
        from helicosim.app import main as app_main  # noqa: PLC0415 (lazy: start-up)

        return app_main(argv)
    except KeyboardInterrupt:  # Ctrl-C where no command handles it (while it starts up)
        print("helicosim: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
