"""pytest plugin (entry point ``pytest11``): every entry of a suite manifest as a test item.

    pytest --helicosim-suite scenarios/suite.toml [--helicosim-fmus native]
           [--helicosim-accept] [--helicosim-baselines DIR] [--helicosim-out DIR] [-n 4]

Each entry is one item, ``SUITE.toml::ENTRY``; it runs the entry as ``helicosim suite``
does (metric bounds and trajectory criteria against the accepted baseline) and fails with
every failed criterion's numbers. ``--helicosim-accept`` stores each run as the entry's
baseline first. Items are independent, so pytest-xdist (``-n``) runs them in parallel
where it is installed. Criteria of severity ``warn`` that do not hold are listed in the
item's report section ``helicosim``; the verdicts go into ``--junitxml`` as properties.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from helicosim.errors import HelicosimError


def pytest_addoption(parser):
    group = parser.getgroup("helicosim", "helicosim scenario suites")
    group.addoption(
        "--helicosim-suite",
        action="append",
        default=[],
        metavar="SUITE.toml",
        help="collect every entry of this suite manifest as a test item (repeatable)",
    )
    group.addoption(
        "--helicosim-accept",
        action="store_true",
        default=False,
        help="store each entry's run as its baseline before checking it",
    )
    group.addoption(
        "--helicosim-fmus",
        choices=("python", "native", "fmi3"),
        default=None,
        help="run the entries on the shipped system with these FMUs",
    )
    group.addoption(
        "--helicosim-baselines", default=None, metavar="DIR", help="baseline folder instead of the suite's"
    )
    group.addoption(
        "--helicosim-out",
        default=None,
        metavar="DIR",
        help="write each entry's results into DIR/<entry> (default: not written)",
    )


def pytest_load_initial_conftests(early_config, parser, args):
    # the manifests are collected like test files given on the command line
    for suite in getattr(early_config.known_args_namespace, "helicosim_suite", None) or []:
        if suite not in args:
            args.append(suite)


def _suites(config) -> set[Path]:
    return {Path(s).resolve() for s in config.getoption("helicosim_suite")}


def pytest_collect_file(file_path, parent):
    if file_path.resolve() in _suites(parent.config):
        return SuiteFile.from_parent(parent, path=file_path)
    return None


class SuiteFile(pytest.File):
    def collect(self):
        from helicosim.harness.batch.suite import check_entries, check_units, load_manifest  # noqa: PLC0415 (lazy: pytest loads the plugin in every run; the suite brings numpy and fmpy)

        config = self.config
        try:
            man = load_manifest(self.path, config.getoption("helicosim_fmus"))
            entries = man.entries
            folder = config.getoption("helicosim_baselines")
            if folder is not None:
                entries = [dataclasses.replace(e, baselines=Path(folder).resolve()) for e in entries]
            if config.getoption("helicosim_accept"):
                entries = [dataclasses.replace(e, accept=True) for e in entries]
            check_units(entries)
            check_entries(man, entries)
        except HelicosimError as exc:
            raise SuiteError(str(exc)) from None
        for entry in entries:
            yield EntryItem.from_parent(self, name=entry.id, entry=entry)

    def repr_failure(self, excinfo):
        if isinstance(excinfo.value, SuiteError):
            return f"{self.path}: {excinfo.value}"
        return super().repr_failure(excinfo)


class SuiteError(Exception):
    """A suite manifest that cannot be loaded (shown as its one-line message)."""


class EntryFailed(Exception):
    def __init__(self, result: dict):
        self.result = result
        super().__init__(result["id"])


class EntryItem(pytest.Item):
    def __init__(self, *, entry, **kwargs):
        super().__init__(**kwargs)
        self.entry = entry

    def runtest(self):
        from helicosim.harness.batch.suite import run_entry  # noqa: PLC0415 (lazy: as in SuiteFile.collect)

        out = self.config.getoption("helicosim_out")
        result = run_entry(self.entry, Path(out) if out else None)
        self.user_properties.append(("status", result["status"]))
        for c in [*result.get("bounds", []), *result.get("checks", [])]:
            self.user_properties.append((c["name"], ("ok: " if c["ok"] else "FAILED: ") + c["message"]))
        lines = [f"WARN {w}" for w in result.get("warnings", [])]
        if result.get("accepted"):
            lines.append(f"accepted as the baseline in {self.entry.baselines / self.entry.id}")
        if lines:
            self.add_report_section("call", "helicosim", "\n".join(lines))
        if result["failures"]:
            raise EntryFailed(result)

    def repr_failure(self, excinfo, style=None):
        if isinstance(excinfo.value, EntryFailed):
            r = excinfo.value.result
            return "\n".join(
                [f"suite entry {r['id']} ({r['scenario']}, {r['controller']}, {r['params']}) failed:"]
                + [f"  FAIL {f}" for f in r["failures"]]
            )
        return super().repr_failure(excinfo, style)

    def reportinfo(self):
        return self.path, None, f"suite entry {self.name}"
