"""Benchmark: writing results.csv of the 200 s tracking run, against the plain repr loop.

    python bench/bench_write.py

Both write shortest round-trip doubles (they read back as the same doubles; orjson writes
exponents without padding, 1e-6 where repr writes 1e-06); prints each time (median of 5,
CPU time) and the ratio, measured in this one run.
"""

from __future__ import annotations

import statistics
import time

from helicosim import harness
from helicosim.harness.api import format_csv_rows


def repr_rows(data) -> str:
    return "".join(",".join(repr(float(x)) for x in row) + "\n" for row in data)


def main() -> int:
    res = harness.run("tracking_gust")
    data = res.data
    parse = lambda text: [[float(x) for x in line.split(",")] for line in text.splitlines()]
    assert parse(repr_rows(data)) == parse(format_csv_rows(data)), "both must read back as the same doubles"
    times = {"repr": [], "helicosim": []}
    for _ in range(5):
        for name, fn in (("repr", repr_rows), ("helicosim", format_csv_rows)):
            t0 = time.thread_time()
            fn(data)
            times[name].append(time.thread_time() - t0)
    med = {k: statistics.median(v) for k, v in times.items()}
    print(f"results.csv rows: {data.shape[0]} x {data.shape[1]} columns")
    for k, v in med.items():
        print(f"{k:<10} {v * 1e3:8.1f} ms")
    print(f"speed-up {med['repr'] / med['helicosim']:.1f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
