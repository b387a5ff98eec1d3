"""Start-up: ``helicosim --version`` and every ``--help`` load neither numpy nor fmpy nor the
harness's machinery, and the help text opens no file (system files, FMUs, scenarios)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.integration

PROBE = r"""
import json, sys
opened = []
sys.addaudithook(lambda event, args: opened.append(str(args[0])) if event == "open" else None)
from helicosim.app import main
try:
    main(sys.argv[1:])
except SystemExit:
    pass
heavy = sorted(m for m in ("numpy", "fmpy", "pandas", "pyarrow", "lxml", "helicosim.harness.api") if m in sys.modules)
data = [p for p in opened if p.endswith((".toml", ".fmu", ".xml", ".csv", ".ssp", ".ssd"))]
print(json.dumps({"heavy": heavy, "data": data}), file=sys.stderr)
"""


def _probe(*argv: str) -> tuple[str, dict]:
    proc = subprocess.run([sys.executable, "-c", PROBE, *argv], capture_output=True, text=True, timeout=60)
    return proc.stdout, json.loads(proc.stderr.strip().splitlines()[-1])


def test_version_loads_nothing_heavy():
    out, seen = _probe("--version")
    assert out.startswith("helicosim ")
    assert seen == {"heavy": [], "data": []}


@pytest.mark.parametrize("argv", [["--help"], ["run", "--help"], ["build", "--help"], ["sweep", "--help"]])
def test_help_reads_no_file_and_loads_nothing_heavy(argv):
    out, seen = _probe(*argv)
    assert "usage: helicosim" in out
    assert seen == {"heavy": [], "data": []}


def test_package_names_still_resolve():
    from helicosim import harness

    assert callable(harness.run) and callable(harness.check_system)
    assert harness.RunResult.__name__ == "RunResult" and harness.Simulation.__name__ == "Simulation"
    assert str(harness.DEFAULT_SYSTEM).endswith("closed_loop.toml")
    with pytest.raises(AttributeError):
        harness.no_such_name  # noqa: B018


def test_submodules_are_reached_as_attributes_of_the_lazy_package():
    code = "from helicosim import harness; print(harness.api.__name__, harness.simulation.__name__)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["helicosim.harness.api", "helicosim.harness.simulation"]
    import helicosim.harness as h

    with pytest.raises(AttributeError):
        h.no_such_thing  # noqa: B018


RUN_PROBE = r"""
import json, sys
from helicosim.app import main
try:
    main(sys.argv[1:])
except SystemExit:
    pass
names = ("importlib.metadata", "numpy.ma", "email", "helicosim.harness.system.ssp_read", "fmpy.ssp")
print(json.dumps(sorted(m for m in sys.modules if m in names or m.startswith(tuple(n + "." for n in names)))),
      file=sys.stderr)
"""


def test_a_run_of_a_toml_system_loads_no_metadata_reader_masked_arrays_or_ssp_reader(variant_fmus, tmp_path):
    argv = ["run", "tracking_gust", "--fmus", "native", "--stop-time", "2", "--window", "0", "2"]
    argv += ["--out", str(tmp_path / "r")]
    proc = subprocess.run(
        [sys.executable, "-c", RUN_PROBE, *argv], capture_output=True, text=True, timeout=120
    )
    assert "run complete" in proc.stdout, proc.stderr
    assert json.loads(proc.stderr.strip().splitlines()[-1]) == []
    manifest = json.loads((tmp_path / "r" / "manifest.json").read_text())
    from importlib import metadata

    assert manifest["versions"]["numpy"] == metadata.version("numpy")
    assert manifest["versions"]["fmpy"] == metadata.version("fmpy")


EXIT_PROBE = r"""
import atexit, gc, sys
from helicosim.__main__ import main
sys.argv = ["helicosim", *sys.argv[1:]]
atexit.register(lambda: print("frozen", gc.get_freeze_count(), file=sys.stderr))
sys.exit(main())
"""


def test_the_process_command_leaves_its_objects_to_the_end_of_the_process(tmp_path):
    """The console script's command freezes what it made (the interpreter's shutdown does not
    walk it); its output is complete and the exit code kept."""
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-c", EXIT_PROBE, "run", "tracking_gust", "--fmus", "native", "--stop-time", "1",
         "--window", "0", "1", "--out", str(out)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    frozen = int(proc.stderr.split("frozen ")[-1].split()[0])
    assert frozen > 10_000  # the modules and the command's objects
    assert (out / "results.csv").read_text().count("\n") == 102  # header and rows 0..100, whole
    bad = subprocess.run(
        [sys.executable, "-c", EXIT_PROBE, "run", "no_such_scenario"], capture_output=True, text=True
    )
    assert bad.returncode == 2 and "frozen" in bad.stderr


def test_main_called_in_a_longer_process_freezes_nothing(capsys):
    import gc

    from helicosim.__main__ import main

    before = gc.get_freeze_count()
    assert main(["--version"]) == 0
    assert gc.get_freeze_count() == before
