"""``helicosim`` (the console script) and ``python -m helicosim``.

``helicosim --version`` is answered from the package's version string alone, without the
command line's parser and the harness behind it (the same line argparse's ``--version``
prints); every other command goes to :func:`helicosim.app.main`.
"""

from __future__ import annotations

import sys


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if args == ["--version"]:
        from helicosim import __version__  # noqa: PLC0415 (lazy: start-up)

        print(f"helicosim {__version__}")
        return 0
    from helicosim.app import main as app_main  # noqa: PLC0415 (lazy: start-up)

    return app_main(argv)


if __name__ == "__main__":
    sys.exit(main())
