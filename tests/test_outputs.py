"""Output paths checked before a run, one writer per file, duplicates dropped on reading, results
never lost to an output error (:mod:`gearpd_jax.outputs` and the commands that use it)."""

import csv
import json
import os

import pytest

import gearpd_jax as gp
from gearpd_jax import outputs as _outputs
from gearpd_jax.cli import app as cli

TINY = ["--diameter-mm", "3", "--hole-depth-mm", "10", "--duration", "0.0005", "--settle",
        "0.0005", "--excitation", "sine", "--no-progress"]


def _one_line_error(capsys, argv, flag):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("gearpd: error:") and flag in err[0], err
    return err[0]


def test_bad_outputs_are_refused_before_the_run(tmp_path, capsys, no_run):
    f = tmp_path / "f"
    f.write_text("mine\n")
    cases_rows = tmp_path / "rows.txt"
    cases_rows.write_text(json.dumps({"config": {}, "n_particles": 1}) + "\n")
    sweep_csv = tmp_path / "sweep.txt"
    sweep_csv.write_text("rpm,diameter_mm,dissipated_per_cycle_J\n")
    before = {p: p.read_text() for p in (f, cases_rows, sweep_csv)}
    checks = [
        (["simulate", *TINY, "--out", str(f)], "--out"),                       # a file
        (["simulate", *TINY, "--out", str(f / "sub")], "--out"),               # under a file
        (["simulate", *TINY, "--plot", str(tmp_path / "fig.xyz")], "--plot"),  # format
        (["simulate", *TINY, "--plot", str(tmp_path / "no" / "fig.png")], "--plot"),
        (["sweep", "--out", str(tmp_path / "nonexistent" / "d" / "x.csv")], "--out"),
        (["sweep", "--out", str(tmp_path / "rows.jsonl")], "--out"),           # the other kind
        (["sweep", "--out", str(cases_rows)], "--out"),                        # holds cases rows
        (["cases", "--out", str(tmp_path)], "--out"),                          # a directory
        (["cases", "--out", str(tmp_path / "x.csv")], "--out"),
        (["cases", "--out", str(sweep_csv)], "--out"),                         # holds a sweep CSV
        (["optimize", "--out", str(f)], "--out"),
    ]
    for argv, flag in checks:
        _one_line_error(capsys, argv, flag)
    assert {p: p.read_text() for p in before} == before  # nothing appended or replaced
    assert not (tmp_path / "nonexistent").exists() and not (tmp_path / "rows.jsonl").exists()


def test_an_earlier_runs_directory_is_refused_without_overwrite(tmp_path, capsys, no_run):
    d = tmp_path / "run"
    d.mkdir()
    (d / "particles_0042.vtk").write_text("old\n")
    msg = _one_line_error(capsys, ["simulate", *TINY, "--out", str(d)], "--out")
    assert "--overwrite" in msg and "particles_0042.vtk" in msg
    (d / "notes.txt").write_text("the user's\n")
    _outputs.check_out_dir(d, overwrite=True)  # accepted with --overwrite
    _outputs.clear_owned(str(d))
    assert sorted(os.listdir(d)) == ["notes.txt"]  # only this command's files go
    _outputs.check_out_dir(d)  # a directory without them is fine


def test_a_result_is_kept_when_its_output_cannot_be_written(tmp_path, capsys, monkeypatch):
    from gearpd_jax import write as _io

    d = tmp_path / "run"
    d.mkdir()
    (d / "particles_0042.vtk").write_text("an earlier run's\n")
    (d / "notes.txt").write_text("the user's\n")
    assert cli.main(["simulate", *TINY, "--json", "--out", str(d), "--overwrite"]) == 0
    out = capsys.readouterr()
    res = json.loads(out.out)
    files = set(os.listdir(d))
    vtk = {f for f in files if f.endswith(".vtk")}
    assert files - vtk == {"notes.txt", "result.json", "energy.csv"}
    assert vtk == {f"particles_{k:04d}.vtk" for k in range(len(vtk))}  # the stale one is gone
    assert json.loads((d / "result.json").read_text())["dissipated_J"] == res["dissipated_J"]

    real = _io.write_outputs

    def full_disk(path, result):
        if os.path.abspath(path) == str(d):
            raise OSError(28, "No space left on device")
        return real(path, result)

    monkeypatch.setattr(_io, "write_outputs", full_disk)
    (tmp_path / "fallback").mkdir()
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path / "fallback"))
    assert cli.main(["simulate", *TINY, "--json", "--out", str(d), "--overwrite"]) == 1
    out = capsys.readouterr()
    assert json.loads(out.out)["dissipated_J"] == res["dissipated_J"]  # printed all the same
    saved = [line.split("saved it to ")[1].split(" instead")[0] for line in out.err.splitlines()
             if "saved it to" in line]
    assert len(saved) == 1 and "No space left" in out.err
    assert saved[0].startswith(str(tmp_path / "fallback"))
    with open(os.path.join(saved[0], "result.json")) as fh:
        assert json.load(fh)["dissipated_J"] == res["dissipated_J"]


def test_one_writer_per_file(tmp_path):
    out = tmp_path / "rows.jsonl"
    with _outputs.exclusive_writer(out, "out"):
        assert f"process {os.getpid()}" in (tmp_path / "rows.jsonl.lock").read_text()
        with pytest.raises(ValueError, match=rf"^out: .*being written by gearpd process {os.getpid()}"):
            with _outputs.exclusive_writer(out, "out"):
                pass
        with pytest.raises(ValueError, match="^out: .*being written"):
            gp.run_cases([gp.SimulationConfig(diameter_mm=3.0)], out=out, progress=False)
    from gearpd_jax.design import sweeps as _sweep

    csv_out = tmp_path / "s.csv"
    with _outputs.exclusive_writer(csv_out, "out_path"):
        with pytest.raises(ValueError, match="^out_path: .*being written"):
            _sweep.sweep(str(csv_out), [600], [3], progress=False)
    assert not csv_out.exists()
    assert not (tmp_path / "rows.jsonl.lock").exists()  # released and removed
    with _outputs.exclusive_writer(out, "out"):  # free again
        pass


def test_duplicate_rows_are_dropped_with_a_warning(tmp_path):
    row = {"config": gp.SimulationConfig(diameter_mm=3.0).to_dict(), "n_particles": 135,
           "diameter_mm": 3.0, "dissipated_J": {"total": 1.0}}
    other = dict(row, config=gp.SimulationConfig(diameter_mm=4.0).to_dict(), diameter_mm=4.0)
    f = tmp_path / "rows.jsonl"
    f.write_text("".join(json.dumps(r) + "\n" for r in (row, other, row)))
    with pytest.warns(UserWarning, match="1 duplicate"):
        rows = gp.read_cases(f)
    assert [r["diameter_mm"] for r in rows] == [3.0, 4.0]

    from gearpd_jax.design.tables import COLUMNS

    s = tmp_path / "sweep.csv"
    with open(s, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        base = dict.fromkeys(COLUMNS, "") | dict(rpm=600, diameter_mm=3, fill=0.6, restitution=0.7,
                                                 load_class=4, excitation="gear", holes=1, seeds=2,
                                                 settle_s="auto", duration_s=0.01,
                                                 dissipated_per_cycle_J=1e-4)
        for d in (3, 4, 3):
            w.writerow(dict(base, diameter_mm=d))
    with pytest.warns(UserWarning, match="1 duplicate"):
        rows = gp.design.read_sweep_csv(s)
    assert [r["diameter_mm"] for r in rows] == [3.0, 4.0]


def test_check_out_file_kinds(tmp_path):
    empty = tmp_path / "empty.jsonl"
    empty.write_text("")
    _outputs.check_out_file(empty, "cases")  # an empty file may be started
    assert _outputs.file_kind(str(empty)) == "empty"
    junk = tmp_path / "junk.jsonl"
    junk.write_text("hello world\n")
    with pytest.raises(ValueError, match="^--out: .*holds something else"):
        _outputs.check_out_file(junk, "cases")
    lst = tmp_path / "list.json"
    lst.write_text('[\n  {"n_particles": 3}\n]\n')  # the notebooks' older JSON lists
    assert _outputs.file_kind(str(lst)) == "cases"
