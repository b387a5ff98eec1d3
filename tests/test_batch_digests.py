"""The shipped suite and the paper study write the same bytes as before the harness was split
into subpackages (main at 432f822): every entry's ``results.csv``, ``metrics.json`` and
``manifest.json``, ``suite.json``, the study's ``tables.csv`` and ``report.md``, and the
robustness sweep's ``sweep.csv``, ``sweep.parquet`` (its content: the bytes carry pyarrow's
version), ``sweep.json`` and ``summary.md``.

What legitimately differs between two checkouts or two invocations is normalized before
hashing, and nothing else: the checkout folder, the output folder and the scenario cache
folder become placeholders; wall and CPU times, creation stamps, the FMUs' GUIDs and SHA-256
(which change with any rebuild of a binary, numbers or not) and the sweep's digest of its
inputs (which covers their paths) are dropped. Change these digests only with an intended
change of the numbers, in that commit.

    python -m tests.test_batch_digests OUT_SUITE OUT_STUDY CHECKOUT   # print the digests
"""

from __future__ import annotations

import hashlib
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parent.parent

SUITE = {
    "suite.json": "0de94e41b574696323ee653242c51e6b872a9d46c864b3ac609ad914641ee86a",
    "astw-paper-stabilization/results.csv": "c3d1ee4e2cef7f84fd342d7c9325f743dab42c270f1170465a5beec379acc5b3",
    "astw-paper-stabilization/metrics.json": "724591978f5a3b8f8fe45ab34d0f5cf7fd5f3e1438a2fd23554b46644ade3466",
    "astw-paper-stabilization/manifest.json": "bb74fc697544723d461a94e5681b4994581b288681541330f55d63dcffa81ce4",
    "astw-paper-tracking/results.csv": "3ca7f9b747298a271f2d1de66ace97e88ee0e4cffabf47b1b867526d0a625e4e",
    "astw-paper-tracking/metrics.json": "1b5d2cfad7be565d4c9fd1d75d66bf79975ed6554645053ac2fda9721e90d84c",
    "astw-paper-tracking/manifest.json": "e666b7cf7ab82bb6dadae363187647af4b432a714d81e84e45b3cd29ee15b65d",
    "astw-rig-stabilization/results.csv": "c86f6074fce961db8f8705e785b54019dd6f0a09ae8ae5799b018e494492368c",
    "astw-rig-stabilization/metrics.json": "a81b1ea55cafbc34f14c41e0b9c0edaadf9069bc1cd4ed26a6cf2f3c2fde1b54",
    "astw-rig-stabilization/manifest.json": "119e1816a43a1c5d15f91961aa9b3a320b14510d961117a006e9f6ce109f9ac8",
    "astw-rig-tracking/results.csv": "f45e81863bcfd5b4bc66ee111048e0ada1f24936603e8438e57b6e3f98c7844a",
    "astw-rig-tracking/metrics.json": "714eb3a0435981fda8022fbae6fd9ce225be5b88184fbeb704108038095731cb",
    "astw-rig-tracking/manifest.json": "d5ca0107abacc5059361bcdbe523418f47cf9cb71ae14348b7e9467ecc2e44c0",
    "astw-rig-turbulent/results.csv": "fa62b6b683fe49a1a71f10d52a7fee338b4678181654af2d4480ed212db8f25e",
    "astw-rig-turbulent/metrics.json": "c1b904cfab0592a2b6e96cf42fa25f98bcc3f795f0aa928d9fb3fca2e91efba9",
    "astw-rig-turbulent/manifest.json": "383ceb2a6d4aa24d36d36ba8065d0db89840dda8dbdfd8e75bb4df3747ae21fc",
    "pid-paper-stabilization/results.csv": "31530464a9dde9673b4be11c6f34a049fb97486368b91fe0f315464230d2dbfa",
    "pid-paper-stabilization/metrics.json": "579f42991b723395de9f2309e1a3dcf40489c2bae68dd1fa1e6638469cd2f560",
    "pid-paper-stabilization/manifest.json": "acb56fdf30fcb64a2728e4c6e1651eed4177007d1d38a8e337b1b588d827f758",
    "pid-paper-tracking/results.csv": "d346a85a30b6f9b006d2104b7b560b1c90cf492d08fa3cd1efb36f506faec8c4",
    "pid-paper-tracking/metrics.json": "c250a2b06d153dfdc0a4b9a315141cc10a00bff8543719c36814800fb62f8e0b",
    "pid-paper-tracking/manifest.json": "ccae21faabb38bdd1e738661d46d8340afa6bfaab84faf1878caad866bc5742f",
    "pid-rig-stabilization/results.csv": "37a7b5d1b308fbedb79bd79d5378c5d4fc97a158861a3daebbb7d792ea226cc7",
    "pid-rig-stabilization/metrics.json": "0e6bfea38cffe6558c7d8a07dce532ed4430756327e2b1762086467bf8ad6828",
    "pid-rig-stabilization/manifest.json": "6b6f52e00a6c06b12dabefaa30095d90b407b75b765018836241b7c65ace25e1",
    "pid-rig-tracking/results.csv": "9c307a90a5fd26d7509cd0320553792c1aee0999cffeea21ad010ad885232fbe",
    "pid-rig-tracking/metrics.json": "a702975275c0d17e57519ccf3ab0babf6efcb1743f535f60a3db1ebc4d5438ef",
    "pid-rig-tracking/manifest.json": "a210154f880d573393966cac115036b73a8d4dbca728e05a66ca0c74c1c59247",
}
STUDY = {
    "tables.csv": "df605a01723ab521bf3e8f60b141662e1f0d977381a449a8d75a682bcabbcc8a",
    "report.md": "87a634d1749c1a40b70745c92ec694dec9bb0442659e9d6ff57028750c844450",
    "robustness/sweep.csv": "e65398a28d6dc9f8fed7a871da96b3c9f86125f498b27a381110bfe2ba587bf4",
    "robustness/sweep.parquet": "1d3f17b732a7010fcc125a45ec324afabd4247380ca93d7a3765043d08249407",
    "robustness/sweep.json": "85ac567f8c4c64ab6ec656e87c58dbb273993611c2be8257680b6b75a69b19dd",
    "robustness/summary.md": "78b352442a9fbfe2070fd79e377a6254e198c67c4c9cdefed194372eccad23bf",
}

#: keys whose values depend on the clock or on where the inputs lie, not on the numbers
_VOLATILE = re.compile(r"(^|_)(time_s|created|wall|cpu)($|_)|^(digest|inputs|guid|sha256)$")


def _drop_volatile(x):
    if isinstance(x, dict):
        return {k: _drop_volatile(v) for k, v in x.items() if not _VOLATILE.search(k)}
    if isinstance(x, list):
        return [_drop_volatile(v) for v in x]
    return x


def parquet_content(path: Path) -> bytes:
    """What a Parquet file holds, without the writer's version strings (pyarrow's
    ``created_by``, pandas' ``creator`` and ``pandas_version``): its fields with their types,
    the rest of the pandas metadata (index, column types) and every column's values."""
    import pyarrow.parquet as pq  # noqa: PLC0415 (lazy: only for the Parquet files)

    table = pq.read_table(path)
    meta = {}
    for key, value in (table.schema.metadata or {}).items():
        doc = json.loads(value) if key == b"pandas" else value.decode()
        if isinstance(doc, dict):
            doc = {k: v for k, v in doc.items() if k not in ("creator", "pandas_version")}
        meta[key.decode()] = doc
    fields = [[f.name, str(f.type), f.nullable] for f in table.schema]
    columns = {name: table.column(name).to_pylist() for name in table.column_names}
    return json.dumps([fields, meta, columns], sort_keys=True).encode("utf-8")


def normalized(path: Path, out: Path, checkout: Path) -> bytes:
    """The bytes of ``path`` with the checkout, output and scenario-cache folders replaced
    by placeholders (text files) and volatile keys dropped (JSON); a Parquet file's content
    (:func:`parquet_content`); other binary files as they are."""
    if path.suffix == ".parquet":
        return parquet_content(path)
    data = path.read_bytes()
    if path.suffix not in (".json", ".md", ".csv"):
        return data
    text = data.decode("utf-8")
    text = text.replace(str(out), "<out>").replace(str(checkout), "<checkout>")
    if "/helicosim/scenarios/" in text:  # (the pattern backtracks over every line of a record)
        text = re.sub(r"[^\s\"'`]*/helicosim/scenarios/[0-9a-f]{16}/", "<scenarios>/", text)
    text = re.sub(r"this invocation took [0-9.]+ s", "this invocation took <t> s", text)
    text = re.sub(r"\| wall time \| [0-9.]+ s \|", "| wall time | <t> s |", text)
    text = re.sub(r"sha256 `[0-9a-f]+\.\.\.` guid `\{[0-9a-f-]+\}`", "sha256 <sha256> guid <guid>", text)
    if path.suffix == ".json":
        text = json.dumps(_drop_volatile(json.loads(text)), sort_keys=True)
    return text.encode("utf-8")


def digests(out: Path, names: list[str], checkout: Path) -> dict[str, str]:
    return {n: hashlib.sha256(normalized(out / n, out, checkout)).hexdigest() for n in names}


def suite_files(out: Path) -> list[str]:
    entries = sorted(p.name for p in out.iterdir() if p.is_dir())
    return ["suite.json"] + [
        f"{e}/{f}" for e in entries for f in ("results.csv", "metrics.json", "manifest.json")
    ]


STUDY_FILES = [
    "tables.csv",
    "report.md",
    "robustness/sweep.csv",
    "robustness/sweep.parquet",
    "robustness/sweep.json",
    "robustness/summary.md",
]


def _helicosim(*args: str) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "helicosim", *args], capture_output=True, text=True, timeout=900
    )
    assert proc.returncode == 0, proc.stderr[-2000:]


@pytest.mark.slow
def test_shipped_suite_writes_the_same_bytes(fmus, tmp_path):
    out = tmp_path / "suite"
    _helicosim("suite", "--fmus", "native", "--jobs", "2", "--out", str(out))
    got = digests(out, suite_files(out), ROOT)
    assert got == SUITE


@pytest.mark.slow
def test_paper_study_and_robustness_sweep_write_the_same_bytes(fmus, tmp_path):
    out = tmp_path / "study"
    _helicosim("study", "--fmus", "native", "--jobs", "2", "--out", str(out))
    assert digests(out, STUDY_FILES, ROOT) == STUDY


if __name__ == "__main__":
    suite_out, study_out, checkout = (Path(a) for a in sys.argv[1:4])
    print("SUITE =", json.dumps(digests(suite_out, suite_files(suite_out), checkout), indent=4))
    print("STUDY =", json.dumps(digests(study_out, STUDY_FILES, checkout), indent=4))
