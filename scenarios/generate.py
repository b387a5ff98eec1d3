"""Generate the scenario CSVs of SPEC §5 from their analytic definitions.

    python -m scenarios.generate [--dt 0.01] [--t-end 200]

writes stabilization.csv, stabilization_gust.csv, tracking.csv, tracking_gust.csv and
turbulent.csv next to this file, sampled every dt with references, their first and second
derivatives, and the disturbance torques.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from harness.scenario import write_scenario
from scenarios.definitions import scenario

HERE = Path(__file__).resolve().parent
SCENARIOS = {
    "stabilization": ("stabilization", False),
    "stabilization_gust": ("stabilization", True),
    "tracking": ("tracking", False),
    "tracking_gust": ("tracking", True),
    "turbulent": ("turbulent", True),
}


def generate(name: str, dt: float = 0.01, t_end: float = 200.0) -> dict[str, np.ndarray]:
    kind, gust = SCENARIOS[name]
    f = scenario(kind, with_gust=gust)
    n = int(round(t_end / dt))
    t = np.arange(n + 1) * dt
    rows = [f(float(x)) for x in t]
    cols = {"time": t}
    for key in rows[0]:
        cols[key] = np.array([r[key] for r in rows])
    return cols


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dt", type=float, default=0.01)
    p.add_argument("--t-end", type=float, default=200.0)
    p.add_argument("--dest", default=str(HERE))
    a = p.parse_args(argv)
    for name in SCENARIOS:
        path = Path(a.dest) / f"{name}.csv"
        write_scenario(path, generate(name, a.dt, a.t_end))
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
