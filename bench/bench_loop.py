"""Benchmark: the harness's closed loop against a minimal raw fmpy loop on the same FMUs.

    python bench/bench_loop.py [--seconds 200]

Both loops run the default system (controller -> plant, Gauss-Seidel, 10 ms) for the
same simulated time. The minimal loop calls fmi2SetReal / fmi2DoStep / fmi2GetReal with
prebuilt ctypes arrays and records nothing; the harness also interpolates the scenario,
converts units and records every output. Prints us per step, the real-time factor and
the ratio harness / minimal, measured in this one run.
"""

from __future__ import annotations

import argparse
import shutil
import time
from pathlib import Path

from helicosim import harness
from helicosim.harness.scenario import write_scenario

ROOT = Path(__file__).resolve().parent.parent


def raw_loop(fmus: dict, seconds: float, h: float = 0.01) -> float:
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave, fmi2Real, fmi2ValueReference

    inst, dirs, vr = {}, [], {}
    for name, path in fmus.items():
        md = read_model_description(str(path))
        vr[name] = {v.name: v.valueReference for v in md.modelVariables}
        d = extract(str(path))
        dirs.append(d)
        f = FMU2Slave(
            guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name
        )
        f.instantiate()
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        f.exitInitializationMode()
        inst[name] = f
    meas = ["eps_meas", "theta_meas", "psi_meas", "eps_dot", "theta_dot", "psi_dot"]
    p_out_vr = (fmi2ValueReference * 6)(*[vr["plant"][n] for n in meas])
    c_in_vr = (fmi2ValueReference * 6)(*[vr["controller"][n] for n in meas])
    c_out_vr = (fmi2ValueReference * 2)(vr["controller"]["Vf"], vr["controller"]["Vb"])
    p_in_vr = (fmi2ValueReference * 2)(vr["plant"]["Vf"], vr["plant"]["Vb"])
    y, u = (fmi2Real * 6)(), (fmi2Real * 2)()
    c, p = inst["controller"], inst["plant"]
    n = int(round(seconds / h))
    t0 = time.perf_counter()
    for k in range(n):
        t = k * h
        p.fmi2GetReal(p.component, p_out_vr, 6, y)
        c.fmi2SetReal(c.component, c_in_vr, 6, y)
        c.fmi2DoStep(c.component, t, h, 1)
        c.fmi2GetReal(c.component, c_out_vr, 2, u)
        p.fmi2SetReal(p.component, p_in_vr, 2, u)
        p.fmi2DoStep(p.component, t, h, 1)
    elapsed = time.perf_counter() - t0
    for f in inst.values():
        f.terminate()
        f.freeInstance()
    for d in dirs:
        shutil.rmtree(d, ignore_errors=True)
    return elapsed


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=200.0)
    a = ap.parse_args(argv)
    out = ROOT / "out" / "bench"
    out.mkdir(parents=True, exist_ok=True)
    csv = out / "zero.csv"
    write_scenario(csv, {"time": [0.0, a.seconds], "eps_ref": [0.0, 0.0], "psi_ref": [0.0, 0.0]})
    fmus = {
        "controller": ROOT / "build/fmus/Heli3DofController.fmu",
        "plant": ROOT / "build/fmus/Heli3Dof.fmu",
    }
    n = int(round(a.seconds / 0.01))
    raw_loop(fmus, 2.0)  # warm-up (imports, first instantiation)
    t_raw = raw_loop(fmus, a.seconds)
    t0 = time.perf_counter()
    res = harness.run(csv, stop_time=a.seconds)
    t_h = time.perf_counter() - t0
    assert res.ok
    print(f"simulated {a.seconds:g} s = {n} steps of 10 ms, two pythonfmu FMUs")
    print(
        f"minimal raw fmpy loop : {t_raw * 1e6 / n:8.1f} us/step, real-time factor {a.seconds / t_raw:6.1f}"
    )
    t_loop = res.manifest["loop_wall_time_s"]
    print(
        f"harness stepping loop : {t_loop * 1e6 / n:8.1f} us/step, real-time factor {a.seconds / t_loop:6.1f}"
    )
    print(
        f"harness whole run     : {t_h * 1e6 / n:8.1f} us/step, real-time factor {a.seconds / t_h:6.1f}"
        "  (loading, contract check, initialization, metrics)"
    )
    print(f"ratio harness loop / minimal loop: {t_loop / t_raw:.3f}   (aim <= 1.2)")
    print(f"ratio harness run  / minimal loop: {t_h / t_raw:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
