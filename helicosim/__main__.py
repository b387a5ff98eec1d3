"""``helicosim`` (the console script) and ``python -m helicosim``.

``helicosim --version`` is answered from the package's version string alone, without the
command line's parser and the harness behind it (the same line argparse's ``--version``
prints); every other command goes to :func:`helicosim.app.main`. A Ctrl-C that no command
handles (one while the program starts up) ends it with exit code 130 and one line.
"""

from __future__ import annotations

import sys


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if args == ["--version"]:
        from helicosim import __version__  # noqa: PLC0415 (lazy: start-up)

        print(f"helicosim {__version__}")
        return 0
    try:
        from helicosim.app import main as app_main  # noqa: PLC0415 (lazy: start-up)

        return app_main(argv)
    except KeyboardInterrupt:  # Ctrl-C where no command handles it (while it starts up)
        print("helicosim: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
