"""``helicosim scenarios``: the shipped scenarios, listed or written as CSVs."""

from __future__ import annotations

from pathlib import Path

from helicosim.errors import HelicosimError
from helicosim.harness.cli.options import EXIT_OK
from helicosim.harness.composition import Composition
from helicosim.pathrule import FolderLock, export

NAME = "scenarios"
HELP = "list the shipped scenarios, or write their CSVs"
DESCRIPTION = "List the shipped scenarios; with --out, write their CSVs into a folder."


def add_arguments(p, app: Composition) -> None:
    p.add_argument("--out", default=None, help="folder to write the CSVs into")
    p.add_argument("--force", action="store_true", help="replace CSVs of the same names in --out")


def run(args, app: Composition) -> int:
    from helicosim.scenarios import generate, library  # noqa: PLC0415 (lazy: start-up)

    if not args.out:
        for name in library.names():
            print(f"{name:<20} {generate.describe(name)}")
        return EXIT_OK
    out = Path(args.out).absolute()
    with FolderLock(out):  # refuses a file, a folder below one, a place where nothing is written
        targets = [out / f"{name}.csv" for name in library.names()]
        odd = [t.name for t in targets if t.exists() and not t.is_file()]
        if odd:  # found before any CSV is written
            raise HelicosimError(
                f"--out {out}: {', '.join(odd)} is not a file; move it or choose another folder"
            )
        there = [t.name for t in targets if t.exists() or t.is_symlink()]
        if there and not args.force:
            raise HelicosimError(
                f"--out {out}: holds {', '.join(there)}; pass --force to replace them or choose another folder"
            )
        for name, target in zip(library.names(), targets, strict=True):

            def write(tmp: Path, name: str = name) -> None:
                generate.write(name, tmp)

            export(target, write)
            print(target)
    return EXIT_OK
