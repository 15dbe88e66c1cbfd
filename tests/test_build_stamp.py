"""`sasa build --if-stale` (sasa.fmi.stamp): the main job reuses FMUs built from the current
sources and options, and builds again when they change or an FMU is gone."""
from __future__ import annotations

import os

from sasa.cli import main
from sasa.fmi import stamp


def _build(out, capsys, *extra) -> tuple[list[str], str]:
    assert main(["build", "--out", str(out), "--no-native", "--quiet", *extra]) == 0
    cap = capsys.readouterr()
    return cap.out.split(), cap.err


def test_if_stale_skips_an_up_to_date_build_and_rebuilds_otherwise(tmp_path, capsys):
    out = tmp_path / "b"
    first, _ = _build(out, capsys, "--if-stale")
    assert first and all(os.path.isfile(p) for p in first)
    mtimes = {p: os.stat(p).st_mtime_ns for p in first}
    again, err = _build(out, capsys, "--if-stale")
    assert "up to date" in err and sorted(again) == sorted(first)
    assert {p: os.stat(p).st_mtime_ns for p in first} == mtimes      # nothing rewritten
    os.remove(first[0])                                              # an FMU gone: build again
    rebuilt, err = _build(out, capsys, "--if-stale")
    assert "up to date" not in err and os.path.isfile(first[0])
    _, err = _build(out, capsys, "--if-stale", "-M", "5")            # other options: build again
    assert "up to date" not in err


def test_fingerprint_follows_the_options_and_a_broken_stamp_is_stale(tmp_path):
    a = stamp.fingerprint({"N": 4})
    assert a == stamp.fingerprint({"N": 4}) != stamp.fingerprint({"N": 5})
    (tmp_path / stamp.STAMP).write_text("{not json")
    assert stamp.up_to_date(tmp_path, a) is None
    fmu = tmp_path / "X.fmu"
    fmu.write_bytes(b"x")
    stamp.write_stamp(tmp_path, a, [fmu])
    assert stamp.up_to_date(tmp_path, a) == [fmu]
    assert stamp.up_to_date(tmp_path, stamp.fingerprint({"N": 5})) is None
