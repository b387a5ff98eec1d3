"""Run FMUs in libcosim (libcosimpy) in a separate process and print observed values.

    python tests/libcosim_runner.py SPEC.json

SPEC: {"step": s, "steps": n, "slaves": {name: fmu}, "connections": [[src, vr, dst, vr]],
"real": [[name, vr, value]], "integer": [[name, vr, value]], "observe": [[name, vr]],
"every": k}. Prints a JSON list of rows (observed values after every k-th step).
libcosim runs in its own process, so its FMU instances (freed whenever Python's garbage
collector reaches the libcosimpy objects) never share the test process with fmpy's.
"""

import json
import os
import sys

from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver
from libcosimpy.CosimSlave import CosimLocalSlave


def main(path):
    with open(path) as f:
        spec = json.load(f)
    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_step_size(step_size=int(round(spec["step"] * 1e9)))
    slaves, idx = [], {}
    for name, fmu in spec["slaves"].items():
        s = CosimLocalSlave(fmu_path=os.fspath(fmu), instance_name=name)
        slaves.append(s)
        idx[name] = ex.add_local_slave(local_slave=s)
    for a, va, b, vb in spec.get("connections", []):
        ex.connect_real_variables(idx[a], va, idx[b], vb)
    for name, vr, value in spec.get("real", []):
        ex.real_initial_value(idx[name], vr, value)
    for name, vr, value in spec.get("integer", []):
        ex.integer_initial_value(idx[name], vr, value)
    obs = CosimObserver.create_last_value()
    ex.add_observer(observer=obs)
    rows = []
    every = spec.get("every", spec["steps"])
    for k in range(1, spec["steps"] + 1):
        if not ex.step():
            raise SystemExit(f"libcosim step {k} failed")
        if k % every == 0:
            rows.append([obs.last_real_values(idx[n], [vr])[0] for n, vr in spec["observe"]])
    print(json.dumps(rows))
    sys.stdout.flush()
    os._exit(0)  # skip interpreter teardown of libcosim objects


if __name__ == "__main__":
    main(sys.argv[1])
