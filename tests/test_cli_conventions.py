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
