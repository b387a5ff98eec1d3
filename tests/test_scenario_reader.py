"""The scenario reader's C-parser path against its cell walk: the same values bit for bit and
the same error (message, row, column) for every table, shipped or generated."""

from __future__ import annotations

import random
from pathlib import Path

import numpy as np
import pytest

from helicosim.errors import ScenarioError
from helicosim.harness.engine import scenario as sc

pytestmark = pytest.mark.unit

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
COLUMNS = ["eps_ref", "psi_ref", "F_eps"]


def _outcome(path, monkeypatch, fast: bool, **kw):
    """(kind, payload): the values' bits, or the error text, of one read."""
    sc._PARSED.clear()
    with monkeypatch.context() as m:
        if not fast:
            m.setattr(sc, "_parse_fast", lambda raw: None)
            m.setattr(sc, "_kept_table", lambda digest, mapped=False: None)
        try:
            s = sc.read_scenario(path, **kw)
        except ScenarioError as exc:
            return "error", str(exc)
    sc._PARSED.clear()
    return "ok", (s.columns, s.time.tobytes(), np.ascontiguousarray(s.values).tobytes(), s.held)


@pytest.mark.parametrize("name", ["tracking_gust.csv", "stabilization.csv", "turbulent.csv"])
def test_shipped_scenarios_take_the_c_path_and_match_the_cell_walk(name, monkeypatch):
    path = SCENARIOS / name
    raw = path.read_bytes()
    assert sc._parse_fast(raw) is not None  # the fast path is the one used
    header = raw.split(b"\n", 1)[0].decode().split(",")[1:]
    fast = _outcome(path, monkeypatch, True, optional=header)
    slow = _outcome(path, monkeypatch, False, optional=header)
    assert fast[0] == "ok" and fast == slow


#: cells a hand-written or generated table may hold: numbers in every spelling, and the wrong ones
TOKENS = [
    "0",
    "0.0",
    "-0.0",
    "1",
    "1.",
    ".5",
    "+1",
    "-2.5e-3",
    "1e5",
    "1E+05",
    "1.0e-400",
    "4.9e-324",
    "1e999",
    "-1e999",
    "123456789012345678901234567890",
    "0.1000000000000000055511151231257827",
    " 1.5",
    "1.5 ",
    "\t2",
    "",
    " ",
    "1e",
    "e1",
    ".",
    "-",
    "+",
    "--1",
    "1.2.3",
    "1_0",
    "0x1",
    "nan",
    "inf",
    "abc",
    '"3"',
    "true",
    "false",
    "2147483648",
    "3.5",
    "1e-7",
    "-1",
]


def _table(rng: random.Random, n_rows: int) -> str:
    header = "time," + ",".join(COLUMNS)
    lines, t = [header], 0.0
    for _ in range(n_rows):
        t += rng.choice([0.0, 0.01, 0.5, -0.01]) if rng.random() < 0.1 else 0.01
        cells = [repr(t)] + [
            rng.choice(TOKENS) if rng.random() < 0.08 else repr(rng.uniform(-3, 3)) for _ in COLUMNS
        ]
        if rng.random() < 0.02:
            cells = cells[:-1]  # a short row
        lines.append(",".join(cells))
    end = rng.choice(["\n", "\r\n", "\n\n", ""])
    sep = "\r\n" if end == "\r\n" else "\n"
    return sep.join(lines) + end


@pytest.mark.parametrize("seed", range(60))
def test_generated_tables_read_the_same_on_both_paths(seed, tmp_path, monkeypatch):
    rng = random.Random(seed)
    path = tmp_path / "s.csv"
    path.write_text(_table(rng, rng.choice([1, 2, 5, 40])), newline="")
    types = rng.choice([{}, {"F_eps": "Integer"}, {"psi_ref": "Boolean"}, {"F_eps": "UInt64"}])
    kw = dict(optional=COLUMNS, types=types, t_start=0.0 if rng.random() < 0.5 else None)
    assert _outcome(path, monkeypatch, True, **kw) == _outcome(path, monkeypatch, False, **kw)


@pytest.mark.parametrize(
    "body, message",
    [
        ("0,1,2,3\n0.01,1,,3\n", "row 3, column 'psi_ref': empty cell"),
        ("0,1,2,3\n0.01,1,x,3\n", "row 3, column 'psi_ref': non-numeric value 'x'"),
        ("0,1,2,3\n0.01,1,2\n", "row 3: 3 cells, expected 4"),
        ("0,1,2,3\n0.01,1,1e999,3\n", "row 3, column 'psi_ref': value '1e999' is not finite"),
        ("0,1,2,3\n0.02,1,2,3\n0.01,1,2,3\n", "row 4, column 'time': time decreases (0.01 after 0.02)"),
        ("0,1,2,3\n1,1,2,3\n1,1,2,3\n1,1,2,3\n", "row 5, column 'time': time 1 appears three times"),
        ("0,1,2,3\n0,1,2,3\n", "row 3, column 'time': the table spans no time"),
        ("0,1,2,3\n\n1,1,2,3\n", "row 3: 0 cells, expected 4"),
    ],
)
def test_errors_name_the_same_row_and_column_on_both_paths(body, message, tmp_path, monkeypatch):
    path = tmp_path / "s.csv"
    path.write_text("time," + ",".join(COLUMNS) + "\n" + body)
    fast = _outcome(path, monkeypatch, True, optional=COLUMNS)
    assert fast == _outcome(path, monkeypatch, False, optional=COLUMNS)
    assert fast[0] == "error" and f"{path}, {message}" in fast[1]


HEAD = ("time," + ",".join(COLUMNS) + "\n").encode()


@pytest.mark.parametrize(
    "raw, message",
    [
        (b"\n" + HEAD + b"0,1,2,3\n1,1,2,3\n", "row 1: the first line is empty"),
        (b"\xef\xbb\xbf\r\n" + HEAD + b"0,1,2,3\n", "row 1: the first line is empty"),
        # only "\n", "\r\n" and "\r" end a line: a form feed or U+2028 is a character of its cell
        (HEAD + b"0,1,2,3\n1,1,2,3\x0c\n2,1,2,3\n", "row 3, column 'F_eps': non-numeric value '3\\x0c'"),
        (HEAD + b"0,1,2,3\n1,1,\xe2\x80\xa82,3\n", "row 3, column 'psi_ref': non-numeric value '\\u20282'"),
        (HEAD + b"0,1,2,3\r1,1,x,3\r", "row 3, column 'psi_ref': non-numeric value 'x'"),
        # a quoted cell over two lines is refused where it starts; the rows after keep their numbers
        (HEAD + b'0,1,"2\n",3\n1,1,2,3\n', "row 2: a quoted cell runs past the end of its line"),
        # other scripts' digits and blanks other than spaces and tabs
        (
            "time,eps_ref,psi_ref,F_eps\n٠,1,2,3\n".encode(),
            "row 2, column 'time': non-numeric value '٠': write numbers in the digits 0-9",
        ),
        (
            HEAD + "0,1,2,3\n1,1,２,3\n".encode(),
            "row 3, column 'psi_ref': non-numeric value '２': write numbers in the digits 0-9",
        ),
        (HEAD + "0,1,2,3\n1,1,\u00a02,3\n".encode(), "row 3, column 'psi_ref': non-numeric value '\\xa02'"),
        # bytes that are not UTF-8: where they are
        (HEAD + b"0,1,2,3\n1,1,\xe9,3\n", "row 3, column 'psi_ref': not UTF-8 text: byte 0xE9"),
        (b"time,eps\xe9ref\n0,1\n", "row 1: not UTF-8 text: byte 0xE9"),
    ],
)
def test_odd_characters_are_refused_where_they_stand(raw, message, tmp_path, monkeypatch):
    path = tmp_path / "s.csv"
    path.write_bytes(raw)
    fast = _outcome(path, monkeypatch, True, optional=COLUMNS)
    assert fast == _outcome(path, monkeypatch, False, optional=COLUMNS)
    assert fast[0] == "error" and f"{path}, {message}" in fast[1], fast[1]


def test_integer_ranges_compare_exactly(tmp_path, monkeypatch):
    # 2**64 is a float equal to float(2**64 - 1): the range check compares Python numbers
    path = tmp_path / "s.csv"
    path.write_text("time,F_eps\n0,18446744073709551616\n1,0\n")
    fast = _outcome(path, monkeypatch, True, optional=["F_eps"], types={"F_eps": "UInt64"})
    assert fast == _outcome(path, monkeypatch, False, optional=["F_eps"], types={"F_eps": "UInt64"})
    assert fast[0] == "error" and "does not fit an UInt64" in fast[1]


@pytest.mark.parametrize("ending", ["\n", "", "\n\n", "\r\n"])
def test_a_large_file_parsed_block_by_block_reads_the_same_bits(tmp_path, monkeypatch, ending):
    """A file of STREAM_PARSE_BYTES or more is parsed from the file, never held whole: the
    same array as from its bytes; endings the block path leaves to the bytes path still read."""
    rng = np.random.default_rng(7)
    n = 3000
    values = rng.standard_normal((n, 2)) * 10.0 ** rng.integers(-9, 9, (n, 2))
    lines = [f"{0.01 * i!r},{float(a)!r},{float(b)!r}" for i, (a, b) in enumerate(values)]
    newline = "\r\n" if ending == "\r\n" else "\n"
    p = tmp_path / "big.csv"
    p.write_bytes((newline.join(["time,eps_ref,psi_ref", *lines]) + ending.replace("\r\n", newline)).encode())
    monkeypatch.setattr(sc, "STREAM_PARSE_BYTES", 1024)
    monkeypatch.setattr(sc, "KEEP_TABLE_BYTES", 1024)
    monkeypatch.setattr(sc, "_BLOCK", 4096)  # many blocks
    monkeypatch.setenv("HELICOSIM_CACHE_DIR", str(tmp_path / "cache"))
    from_file = sc._parse_fast_file(p)
    assert (from_file is None) == (ending in ("\n\n", "\r\n"))
    sc._PARSED.clear()
    got = sc.read_scenario(p, ["eps_ref", "psi_ref"])
    expected = sc._parse_fast(p.read_bytes())
    assert expected is not None
    assert np.array_equal(got.values.view(np.uint64), expected[1][:, 1:].view(np.uint64))
    assert np.array_equal(got.time.view(np.uint64), expected[1][:, 0].view(np.uint64))
