"""Shared fixtures: the built FMUs (built once if missing) and FMU-running helpers."""

from __future__ import annotations

import gc
import sys
from pathlib import Path

import numpy as np
import pytest
from waiting import reap

from helicosim.paths import fmu_dir

ROOT = Path(__file__).resolve().parent.parent
FMU_DIR = fmu_dir()


@pytest.fixture(autouse=True)
def _no_child_outlives_its_test():
    """A child a test started with waiting.popen and left running is killed (with whatever it
    started) when the test ends, whether it passed or failed."""
    yield
    reap()


@pytest.fixture(autouse=True)
def _gc_as_it_was():
    """The collector's thresholds as before the test (a command run in-process, through
    ``helicosim.__main__.main``, raises them for the process: the rest of the session keeps
    CPython's)."""
    thresholds = gc.get_threshold()
    yield
    gc.set_threshold(*thresholds)


#: FMU variant -> its folder under the FMU folder (pythonfmu; native C FMI 2.0 and 3.0)
VARIANTS = {"python": ".", "native": "native", "fmi3": "fmi3"}


@pytest.fixture(scope="session")
def variant_fmus() -> dict[str, dict[str, Path]]:
    """{variant: {"plant": Heli3Dof.fmu, "controller": Heli3DofController.fmu}} for the
    pythonfmu, native FMI 2.0 and FMI 3.0 builds, building them if any is absent."""
    out = {
        v: {"plant": FMU_DIR / d / "Heli3Dof.fmu", "controller": FMU_DIR / d / "Heli3DofController.fmu"}
        for v, d in VARIANTS.items()
    }
    if not all(p.is_file() for pair in out.values() for p in pair.values()):
        from helicosim.build import build_all

        build_all(FMU_DIR)
    return {v: {k: p.resolve() for k, p in pair.items()} for v, pair in out.items()}


@pytest.fixture(scope="session")
def fmus(variant_fmus) -> dict[str, Path]:
    """Paths of the pythonfmu Heli3Dof.fmu and Heli3DofController.fmu."""
    return variant_fmus["python"]


@pytest.fixture(scope="session")
def heli_deg_fmu(fmus, tmp_path_factory) -> Path:
    """HeliDeg.fmu (tests/data/heli_deg.py): the plant with degree-unit ports and other names."""
    from helicosim.build import build_fmu

    return build_fmu(ROOT / "tests" / "data" / "heli_deg.py", tmp_path_factory.mktemp("fmu"))


@pytest.fixture(scope="session")
def plant_fmu(fmus) -> Path:
    return fmus["plant"]


@pytest.fixture(scope="session")
def controller_fmu(fmus) -> Path:
    return fmus["controller"]


class Slave:
    """A minimal test driver for one FMU: start values, steps, outputs by name.

    Instantiation, log capture and cleanup are the harness's :class:`helicosim.harness.master.Instance`.
    """

    def __init__(
        self, path: Path, start: dict | None = None, name: str = "inst", t_stop=None, t0: float = 0.0
    ):
        from fmpy import read_model_description

        from helicosim.harness.engine.loop import Instance

        self.md = read_model_description(str(path))
        self.vr = {v.name: v for v in self.md.modelVariables}
        self.instance = Instance(name, path, self.md)
        self.fmu = self.instance.fmu
        self.messages = self.instance.messages
        self.start = dict(start or {})
        self.t_stop = t_stop
        self.t0 = t0
        self.initialize()

    def initialize(self):
        for k, v in self.start.items():
            self.instance.set_value(k, v)
        self.fmu.setupExperiment(startTime=self.t0, stopTime=self.t_stop)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.instance.initialized = True
        self.k = 0

    def set(self, name, value):
        self.instance.set_value(name, value)

    def get(self, *names):
        vals = self.fmu.getReal([self.vr[n].valueReference for n in names])
        return vals[0] if len(names) == 1 else vals

    def step(self, h=0.01):
        """One doStep at t = t0 + k h; returns the FMI status (raises FMICallException on Error)."""
        st = self.fmu.fmi2DoStep(self.fmu.component, self.t0 + self.k * h, h, 1)
        self.k += 1
        return st

    def close(self):
        self.instance.close()


@pytest.fixture
def slave_factory():
    made = []

    def make(path, start=None, name="inst", t_stop=None, t0=0.0):
        s = Slave(path, start, name, t_stop, t0)
        made.append(s)
        return s

    yield make
    for s in made:
        s.close()


def load_params(name: str) -> dict:
    """The plant values of a parameter-set file of systems/params."""
    import tomllib

    return tomllib.loads((ROOT / "systems" / "params" / f"{name}.toml").read_text())["plant"]


def scenario_function(csv: Path):
    """scenario(t) -> dict from a scenario CSV through the harness's interpolation."""
    from helicosim.harness.engine.scenario import read_scenario

    scen = read_scenario(
        csv,
        optional=[
            "eps_ref",
            "eps_ref_dot",
            "eps_ref_ddot",
            "psi_ref",
            "psi_ref_dot",
            "psi_ref_ddot",
            "F_eps",
            "F_theta",
            "F_psi",
        ],
    )

    def f(t):
        row = scen.sample(np.array([t]))[0]
        return dict(zip(scen.columns, row.tolist()))

    return f


def run_libcosim(tmp_path, spec: dict) -> list[list[float]]:
    """Run a libcosim execution in a child process (helicosim.harness.hosts.others): SPEC
    {"step", "steps", "slaves", "connections", "real": [[name, vr, value]], "integer": [...],
    "observe": [[name, vr]], "every": k}; returns the observed values after every k-th step
    (default: after the last)."""
    import json
    import subprocess

    start = [[n, vr, "Real", v] for n, vr, v in spec.get("real", [])]
    start += [[n, vr, "Integer", v] for n, vr, v in spec.get("integer", [])]
    run = {**spec, "start": start, "inputs": [], "rows": [], "connections": spec.get("connections", [])}
    p, out = tmp_path / "libcosim_spec.json", tmp_path / "libcosim.npy"
    p.write_text(json.dumps(run, default=str))
    proc = subprocess.run(
        [sys.executable, "-m", "helicosim.harness.hosts.others", "libcosim", str(p), str(out)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    every = spec.get("every", spec["steps"])
    return np.load(out)[every - 1 :: every].tolist()


@pytest.fixture(scope="session")
def counter_fmu(tmp_path_factory) -> Path:
    """TypedCounter.fmu (tests/data/typed_counter.py) built with pythonfmu's own builder, as a
    third party would: pythonfmu's binary without helicosim's C front."""
    import subprocess

    dest = tmp_path_factory.mktemp("typed")
    script = ROOT / "tests" / "data" / "typed_counter.py"
    proc = subprocess.run(
        [sys.executable, "-m", "pythonfmu", "build", "-f", str(script), "-d", str(dest)],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    return dest / "TypedCounter.fmu"


def inject_do_step_status(monkeypatch, instance: str, t_from: float, status: int) -> None:
    """Make the native doStep of instance ``instance`` answer ``status`` from ``t_from`` on
    (a C function pointer in front of the FMU's, so both master loops call it)."""
    import ctypes

    from fmpy.fmi2 import FMU2Slave

    original = FMU2Slave.instantiate
    step_type = ctypes.CFUNCTYPE(
        ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int
    )

    def instantiate(self, *args, **kwargs):
        result = original(self, *args, **kwargs)
        if self.instanceName == instance:
            do_step = self._functions["fmi2DoStep"]
            self._functions["fmi2DoStep"] = step_type(
                lambda c, t, h, flag: status if t >= t_from - 1e-9 else do_step(c, t, h, flag)
            )
        return result

    monkeypatch.setattr(FMU2Slave, "instantiate", instantiate)


TIERS = ("unit", "fmu", "integration")


def pytest_collection_modifyitems(config, items):
    """Every test belongs to exactly one tier (a module's ``pytestmark``): ``-m unit`` runs
    the math alone, ``-m fmu`` the FMUs one at a time, ``-m integration`` the rest."""
    here = Path(__file__).parent
    wrong = [
        item.nodeid
        for item in items
        if Path(item.path).parent == here and sum(item.get_closest_marker(t) is not None for t in TIERS) != 1
    ]
    if wrong:
        raise pytest.UsageError(
            "tests without exactly one tier marker (unit, fmu, integration): " + ", ".join(wrong[:5])
        )


def environment_differences(constraints: Path = ROOT / "constraints.txt") -> list[str]:
    """The installed packages whose versions differ from ``constraints.txt`` (the versions
    the digests in these tests were taken with), as "name installed (pinned version)"."""
    from importlib.metadata import PackageNotFoundError, version  # noqa: PLC0415

    out = []
    for line in constraints.read_text().splitlines():
        name, sep, pinned = line.split("#", 1)[0].strip().partition("==")
        if not sep:
            continue
        try:
            installed = version(name)
        except PackageNotFoundError:
            installed = "missing"
        if installed != pinned:
            out.append(f"{name} {installed} (pinned {pinned})")
    return out


def pytest_report_header(config):
    """Whether this environment is the pinned one: a digest test that fails elsewhere may
    fail for a library's version (a Parquet writer's, a BLAS's), not for the code."""
    if not (ROOT / "constraints.txt").is_file():
        return None
    differ = environment_differences()
    if not differ:
        return "environment: the versions of constraints.txt"
    return (
        "environment: differs from constraints.txt: "
        + ", ".join(differ[:8])
        + (" ..." if len(differ) > 8 else "")
    )
