"""Scenario CSV reading on the 20k-row tracking scenario (CPU time, interleaved repeats,
medians), as a new process reads it. Three paths:

- ``parse_ms``: the C-parser path (the table kept in no cache: a first read);
- ``cell_walk_ms``: the cell walk that words errors, on the same file (no C parser);
- ``kept_ms``: the table kept in the scenario cache by an earlier read (its check sum
  verified; no parse), its digest kept by the earlier process (no hash).

Prints one JSON line."""

from __future__ import annotations

import json
import statistics
import time
from pathlib import Path

from helicosim import filehash
from helicosim.harness.engine import scenario as sc

PATH = Path(__file__).resolve().parents[1] / "scenarios" / "tracking_gust.csv"


def main(repeats: int = 7) -> dict:
    header = PATH.read_text().split("\n", 1)[0].split(",")[1:]
    sc.read_scenario(PATH, optional=header)  # loads the parser's modules, keeps the table
    got: dict[str, list[float]] = {"parse": [], "cell_walk": [], "kept": []}
    for _ in range(repeats):
        for path in got:
            got[path].append(_timed(path, header))
    out = {"scenario_rows": sum(1 for _ in PATH.open()) - 1}
    out |= {f"{k}_ms": round(1e3 * statistics.median(v), 2) for k, v in got.items()}
    out["cell_walk_over_parse"] = round(out["cell_walk_ms"] / out["parse_ms"], 2)
    return out


def _timed(path: str, header) -> float:
    sc._PARSED.clear()
    filehash._DIGESTS.clear()
    filehash.PERSISTENT = path == "kept"  # a first read: no digest kept by another process
    saved = sc._parse_fast, sc._kept_table
    if path != "kept":
        sc._kept_table = lambda digest, mapped=False: None
    if path == "cell_walk":
        sc._parse_fast = lambda raw: None
    try:
        t0 = time.process_time()
        sc.read_scenario(PATH, optional=header)
        return time.process_time() - t0
    finally:
        sc._parse_fast, sc._kept_table = saved
        filehash.PERSISTENT = True


if __name__ == "__main__":
    print(json.dumps(main()))
