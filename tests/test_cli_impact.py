"""`dem impact ... --json` in-process: Chung & Ooi test 2 (Al alloy on a rigid wall) and the
one-line exit-code-2 error path."""
from __future__ import annotations

import json

import pytest

from dem.cli.main import main

AL = ["impact", "--model", "hertz", "--target", "wall", "--radius", "0.1", "--density", "2699",
      "--youngs", "70e9", "--poisson", "0.3", "--restitution", "1.0", "--friction", "0",
      "--vn", "0.2", "--steps-per-contact", "500", "--json"]
KEYS = ("contact_duration_s", "max_overlap_m", "max_normal_force_N", "restitution",
        "rebound_vt_m_s", "rebound_omega_rad_s")


def _with(args, flag, value):
    out = list(args)
    out[out.index(flag) + 1] = value
    return out


def test_impact_json_al_alloy(capsys):
    assert main(AL) == 0
    data = json.loads(capsys.readouterr().out)
    for k in KEYS:
        assert k in data and isinstance(data[k], float), k
    # Chung & Ooi (2011) test 2, Al alloy: 49.72 um, 11.37 kN, 731.7 us, elastic, no spin
    assert data["max_overlap_m"] == pytest.approx(49.72e-6, rel=0.02)
    assert data["max_normal_force_N"] == pytest.approx(11.37e3, rel=0.02)
    assert data["contact_duration_s"] == pytest.approx(731.7e-6, rel=0.02)
    assert data["restitution"] == pytest.approx(1.0, rel=0.01)
    assert data["rebound_vt_m_s"] == pytest.approx(0.0, abs=1e-12)
    assert data["rebound_omega_rad_s"] == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("args, name", [
    (_with(AL, "--radius", "-0.1"), "radius"),
    (_with(AL, "--restitution", "1.5"), "restitution"),
    ([a for i, a in enumerate(AL) if a != "--youngs" and AL[i - 1] != "--youngs"], "youngs"),
])
def test_impact_bad_input(capsys, args, name):
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.strip() and "\n" not in err.strip(), err
    assert name in err
    assert "Traceback" not in err
