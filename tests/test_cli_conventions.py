"""Conventions shared by the two command lines: --version, defaults in --help, and the
--scale default note (dem hopper and calib fit default to paper and say so; dem fill and
dem anchor default to quick, the default every command moves to)."""
import subprocess
import sys

import pytest

from _calib_helpers import REPO, _env, calib
from dem.util.cli import SCALE_DEFAULT_TO_COME, scale_given_or


def _run(module, args):
    return subprocess.run([sys.executable, "-m", module, *args], cwd=REPO, env=_env(None, False),
                          capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("module", ["dem.cli", "calib.cli"])
def test_version_and_defaults_in_help(module):
    r = _run(module, ["--version"])
    assert r.returncode == 0 and r.stdout.split()[-1][0].isdigit(), r.stdout + r.stderr
    sub = "hopper" if module == "dem.cli" else "fit"
    r = _run(module, [sub, "--help"])
    assert r.returncode == 0
    assert "--opening" in r.stdout and "0.032" in r.stdout          # the outlet's default is shown
    assert "default paper" in " ".join(r.stdout.split())           # and the scale's, with its future


def test_scale_note_only_when_left_out(capsys):
    assert scale_given_or("quick", "paper", "dem hopper") == "quick"
    assert capsys.readouterr().err == ""
    assert scale_given_or(None, "paper", "dem hopper") == "paper"
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "dem hopper: --scale not given: paper" in err and "--scale paper" in err
    assert scale_given_or(None, SCALE_DEFAULT_TO_COME, "dem fill") == SCALE_DEFAULT_TO_COME
    assert scale_given_or(None, "paper", "calib fit", note=False) == "paper"
    assert capsys.readouterr().err == ""


def test_calib_fit_without_scale_says_paper(tmp_path):
    r = calib(["fit", "--target", "repose_deg=30+-1", "--storage", str(tmp_path / "s.db"), "--study", "s",
               "--trials", "1", "--no-reach-check"], tmp_path, analytic=True)
    assert r.returncode == 0, r.stderr
    assert "calib fit: --scale not given: paper" in r.stderr
    assert "scale paper" in r.stdout


def _subparsers(module):
    import argparse
    if module == "dem":
        from dem.cli.commands import register_all
        from dem.cli.main import _EXTRA_COMMANDS, build_parser
        register_all(_EXTRA_COMMANDS)
    else:
        from calib.cli import build_parser
    p = build_parser()
    sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices


@pytest.mark.parametrize("module", ["dem", "calib"])
def test_every_flag_has_help(module):
    for cmd, sp in _subparsers(module).items():
        missing = [a.option_strings[-1] for a in sp._actions if a.option_strings and not a.help]
        assert not missing, f"{module} {cmd}: flags without help: {missing}"


def test_dem_commands_share_json_progress_and_film_spellings():
    cmds = _subparsers("dem")
    for cmd, sp in cmds.items():
        opts = {o for a in sp._actions for o in a.option_strings}
        assert "--json" in opts, cmd
    for cmd in ("hopper", "orifice", "fill", "anchor"):          # the long-running ones
        sp = cmds[cmd]
        base = ["--out", "x"] + (["--diameter", "0.03"] if cmd == "orifice" else [])
        assert sp.parse_args([*base, "--no-progress"]).progress is False
        assert sp.parse_args([*base, "--progress"]).progress is True
    for cmd in ("hopper", "anchor"):                              # --video kept as the former spelling
        sp = cmds[cmd]
        assert sp.parse_args(["--out", "x", "--film"]).video and sp.parse_args(["--out", "x", "--video"]).video
    # defaults unchanged: bars on for fill and anchor, off for hopper and orifice
    assert cmds["fill"].parse_args(["--out", "x"]).progress and cmds["anchor"].parse_args(["--out", "x"]).progress
    assert not cmds["hopper"].parse_args(["--out", "x"]).progress


def test_calib_commands_that_end_with_a_result_take_json():
    for cmd, sp in _subparsers("calib").items():
        opts = {o for a in sp._actions for o in a.option_strings}
        assert "--json" in opts, cmd


def test_worker_and_report_json(tmp_path):
    import json
    db = str(tmp_path / "s.db")
    r = calib(["fit", "--target", "repose_deg=30+-1", "--storage", db, "--study", "s", "--trials", "2",
               "--scale", "quick", "--no-reach-check", "--quiet"], tmp_path, analytic=True)
    assert r.returncode == 0, r.stderr
    r = calib(["worker", "--storage", db, "--trials", "3", "--json"], tmp_path, analytic=True)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["trials_finished"] == 3
    r = calib(["report", "--storage", db, "--out", str(tmp_path / "rep"), "--json"], tmp_path)
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout)
    assert res["study"] == "s" and res["trials"] == 3 and res["report"].endswith("index.html")
