"""Bad suite input is refused before any run: one line naming the manifest and the entry
(or the option), exit 2, no traceback, no entry run. Small manifests on the native FMUs."""

from __future__ import annotations

import pytest

from helicosim.harness.cli.main import main

pytestmark = pytest.mark.integration

ENTRY = 'id = "e"\nscenario = "stabilization"\nstop_time = 1.0\nwindow = [0.0, 1.0]\n'


def _suite(tmp_path, entry: str = ENTRY, head: str = "") -> str:
    man = tmp_path / "s.toml"
    man.write_text(f"{head}[[entry]]\n{entry}")
    return str(man)


def _refused(capsys, argv: list[str], out, message: str) -> str:
    """``helicosim suite ARGV`` exits 2 with ``message`` on one line and runs no entry."""
    assert main(["suite", *argv, "--fmus", "native", "--jobs", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err, err
    assert len(err.strip().splitlines()) == 1, err
    assert not (out / "e").exists() and not (out / "suite.json").is_file(), "no run started"
    return err


@pytest.mark.parametrize(
    ("entry_id", "options", "taken"),
    [
        ("suite.json", [], "the suite's summary"),
        ("j.xml", ["--junit", "{out}/j.xml"], "the JUnit file (--junit)"),
        ("dash", ["--html", "{out}/dash"], "the dashboard (--html)"),
        ("index.html", ["--html", "{out}"], "the dashboard's index (--html)"),
    ],
)  # fmt: skip
def test_an_entry_id_the_suite_writes_itself_at_the_top_of_out_is_refused(
    variant_fmus, tmp_path, capsys, entry_id, options, taken
):
    out = tmp_path / "o"
    man = _suite(tmp_path, ENTRY.replace('"e"', f'"{entry_id}"'))
    argv = [man, *(o.format(out=out) for o in options)]
    err = _refused(
        capsys, argv, out, f"{man}: entry[0] ({entry_id}).id = '{entry_id}': --out {out} holds {taken}"
    )
    assert "give the entry another id" in err
    assert not (out / entry_id).exists()


@pytest.mark.parametrize(
    ("head", "entry", "message"),
    [
        ('baselines = "bl"\n[defaults]\ncheck = [{ kind = "tube", signals = ["plant.nope"], abs = 1e-6 }]\n', ENTRY,
         "entry[0] (e).check: tube plant.nope: the run records no signal 'plant.nope' (signals: controller.Vf, "),
        ('baselines = "bl"\n', ENTRY + 'check = [{ kind = "metric", metric = "nope" }]\n',
         "entry[0] (e).check: metric nope: the system computes no metric 'nope' (metrics: "),
        ("", ENTRY + 'record = ["plant.nope"]\n', "entry[0] (e).record: the run records no signal 'plant.nope'"),
        ("", ENTRY + "max = { mean_abs_e_eps_deg = nan }\n",
         "entry[0] (e).max.mean_abs_e_eps_deg: nan must be a finite number"),
        ("[defaults]\nmin = { std_Vf = inf }\n", ENTRY, "entry[0] (e).min.std_Vf: inf must be a finite number"),
        ("", ENTRY + "max = { nope = 5.0 }\n", "entry[0] (e).max.nope: the system computes no metric 'nope' (metrics: "),
        ("", ENTRY.replace('scenario = "stabilization"', 'csv = "missing.csv"'), "entry[0] (e): {tmp}/missing.csv: no such scenario file"),
        ("", ENTRY + 'system = "nosuch.toml"\n', "entry[0] (e): {tmp}/nosuch.toml: no such system file"),
        ("", ENTRY.replace("[0.0, 1.0]", "[0.5, 60.0]"),
         "entry[0] (e): metric window [0.5, 60] s ends after the run [0, 1] s"),
        ("", ENTRY + "baseline_interval = 0.015\n",
         "entry[0] (e).baseline_interval: 0.015 s is not a multiple of the system's step 0.01 s"),
        ("", ENTRY + 'set = { "plant.M_h" = "abc" }\n', "entry[0] (e): start value: plant.M_h = 'abc' is not a valid Real"),
    ],
)  # fmt: skip
def test_an_entry_mistake_exits_2_naming_the_entry_before_any_run(
    variant_fmus, tmp_path, capsys, head, entry, message
):
    man = _suite(tmp_path, entry, head)
    _refused(capsys, [man], tmp_path / "o", f"{man}: " + message.format(tmp=tmp_path))


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("plant.M_h=abc", "--set: plant.M_h = 'abc' is not a valid Real"),
        ("plant.nope=1", "--set: plant has no variable 'nope' (model Heli3Dof)"),
        ("plant.M_h=-5", "--set: plant.M_h = -5 is outside its declared range [0, inf] kg"),
        ("nope.x=1", "--set: nope.x: no component named 'nope' (components: controller, plant)"),
    ],
)
def test_a_bad_set_value_for_every_entry_exits_2_naming_set_before_any_run(
    variant_fmus, tmp_path, capsys, value, message
):
    """A --set value goes to every entry: its error names --set, not the first entry it was
    merged into (an entry's own ``set`` is named by the entry: see above)."""
    man = _suite(tmp_path)
    err = _refused(capsys, [man, "--set", value], tmp_path / "o", message)
    assert "entry[0]" not in err


@pytest.mark.parametrize(
    ("option", "target", "message"),
    [
        ("--junit", "{tmp}/folder", "--junit {tmp}/folder: is a folder; give the file to write (e.g. {tmp}/folder/suite.xml)"),
        ("--junit", "{tmp}/o/suite.json", "--junit {tmp}/o/suite.json: the suite writes its results there"),
        ("--junit", "{tmp}/file/j.xml", "--junit {tmp}/file/j.xml: cannot use it: Not a directory"),
        ("--junit", "/proc/helicosim-x.xml", "--junit /proc/helicosim-x.xml: cannot write there"),
        ("--html", "{tmp}/file", "--html {tmp}/file: is an existing file, not a folder"),
        ("--html", "{tmp}/file/dash", "--html {tmp}/file/dash: {tmp}/file is a file, not a folder"),
        ("--html", "/proc/helicosim-x", "--html /proc/helicosim-x: cannot write there"),
        ("--out", "{tmp}/file", "--out {tmp}/file: is an existing file, not a folder"),
    ],
)  # fmt: skip
def test_a_report_target_that_cannot_be_written_exits_2_before_any_run(
    variant_fmus, tmp_path, capsys, option, target, message
):
    (tmp_path / "folder").mkdir()
    (tmp_path / "file").write_text("mine")
    man = _suite(tmp_path)
    argv = [man, option, target.format(tmp=tmp_path)]
    out = tmp_path / "o"
    if option == "--out":
        argv, out = argv[:1], tmp_path / "file"
        assert main(["suite", *argv, "--fmus", "native", "--jobs", "1", "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert message.format(tmp=tmp_path) in err and len(err.strip().splitlines()) == 1, err
    else:
        _refused(capsys, argv, out, message.format(tmp=tmp_path))
    assert (tmp_path / "file").read_text() == "mine"


def test_the_junit_file_and_dashboard_inside_out_are_written_beside_the_entries(
    variant_fmus, tmp_path, capsys
):
    out = tmp_path / "o"
    argv = [_suite(tmp_path), "--fmus", "native", "--jobs", "1", "--out", str(out)]
    assert main(["suite", *argv, "--junit", str(out / "j.xml"), "--html", str(out / "dash")]) == 0
    assert (out / "j.xml").is_file() and (out / "dash" / "index.html").is_file()
    assert (out / "e" / "manifest.json").is_file() and (out / "suite.json").is_file()
    assert sorted(p.name for p in out.iterdir()) == ["dash", "e", "j.xml", "suite.json"], (
        "no file left behind"
    )


def test_an_entry_id_that_is_the_baseline_folder_in_out_is_refused(variant_fmus, tmp_path, capsys):
    out = tmp_path / "o"
    man = _suite(tmp_path, ENTRY.replace('"e"', '"bl"'), 'baselines = "o/bl"\n')
    message = f"{man}: entry[0] (bl).id = 'bl': --out {out} holds the baseline folder under that name"
    _refused(capsys, [man], out, message)


@pytest.mark.parametrize(
    ("entry_id", "options", "message"),
    [
        ("e", ["--junit", "{out}/e/results.csv"], "--junit {out}/e/results.csv: inside the run folder of entry 'e'"),
        ("e", ["--html", "{tmp}/h", "--junit", "{tmp}/h/e.html"], "the dashboard (--html {tmp}/h) writes its page e.html there"),
        ("e", ["--html", "{tmp}/h", "--junit", "{tmp}/h/index.html"], "writes its page index.html there"),
        ("index", ["--html", "{tmp}/h"], ".id = 'index': the dashboard (--html {tmp}/h) writes its index as index.html"),
    ],
)  # fmt: skip
def test_no_report_overwrites_another_or_a_run(variant_fmus, tmp_path, capsys, entry_id, options, message):
    out = tmp_path / "o"
    man = _suite(tmp_path, ENTRY.replace('id = "e"', f'id = "{entry_id}"'))
    argv = [man, *(o.format(out=out, tmp=tmp_path) for o in options)]
    assert main(["suite", *argv, "--fmus", "native", "--jobs", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message.format(out=out, tmp=tmp_path) in err and "Traceback" not in err, err
    assert not (out / entry_id).exists(), "no run started"
