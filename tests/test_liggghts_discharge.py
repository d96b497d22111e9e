"""A small cohesive hopper discharge against LIGGGHTS 3.8 itself (studies/liggghts_cohesion/
discharge.py: the seed's hopper, 3.2 cm outlet 5 cm above the floor, 500 Hertz spheres of
1.2-2.4 mm, SJKR cohesion between spheres, the same start positions and time step in both
engines). Measured numbers: studies/liggghts_cohesion/README.md.

* Flow: at K_FLOW = 1e5 J/m3 the flow rates of one seed agree within TOLERANCE, 3 standard
  deviations of the ratio of two runs as given by the measured seed scatter (the README's 6-seed
  means agree within 3.3 %).
* Arching: at K_JAM = 2.5e5 J/m3 neither engine discharges (both stop near 1.75e5). This is the
  check that would catch a cohesion off by a factor 2: the former attraction (half of LIGGGHTS')
  at 2.5e5 is the present one at 1.25e5, which flows (0.321 and 0.287 kg/s, seeds 0 and 1; 1.5e5
  flows for all of 8 seeds). The flow check alone would not: at this size the rate changes by
  only about 10 % between k/2 and k below the arching range. The arch is judged 0.1 s after the
  opening (a flowing hopper has then discharged most of its mass).

About 30 s: 4 runs of 4-9 s. Needs the ``liggghts`` binary (skipped without it, failing where CI
is set: tests/_liggghts.py).
"""
from __future__ import annotations

import importlib.util
import os

import numpy as np

from _liggghts import liggghts_binary

_PATH = os.path.join(os.path.dirname(__file__), "..", "studies", "liggghts_cohesion", "discharge.py")
_spec = importlib.util.spec_from_file_location("liggghts_discharge", _PATH)
discharge = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(discharge)

K_FLOW = 1e5
K_JAM = 2.5e5
SEEDS = (0,)
#: per-run flow-rate scatter (sample std / mean) at K_FLOW over seeds 0-5: 0.048 (engine), 0.058
#: (LIGGGHTS); pooled 0.053. The ratio of two means of len(SEEDS) runs each then has a relative
#: std of about sqrt(2 / len(SEEDS)) x 0.053; the tolerance is 3 of those (22 % for 1 seed).
SCATTER = 0.053
TOLERANCE = 3.0 * np.sqrt(2.0 / len(SEEDS)) * SCATTER


def test_discharge_rate_matches_liggghts(tmp_path):
    exe = liggghts_binary()
    ours = [discharge.run_engine(s, K_FLOW) for s in SEEDS]
    peer = [discharge.run_liggghts(s, K_FLOW, workdir=str(tmp_path), exe=exe) for s in SEEDS]
    for r in ours + peer:
        assert r["discharged_fraction"] > 0.95, "the hopper should empty at this cohesion"
    w_ours = np.mean([r["flow_kg_per_s"] for r in ours])
    w_peer = np.mean([r["flow_kg_per_s"] for r in peer])
    assert abs(w_ours / w_peer - 1.0) < TOLERANCE, (w_ours, w_peer)


def test_cohesive_arch_matches_liggghts(tmp_path):
    exe = liggghts_binary()
    ours = discharge.run_engine(0, K_JAM, run_s=0.1)
    peer = discharge.run_liggghts(0, K_JAM, workdir=str(tmp_path), exe=exe, run_s=0.1)
    assert peer["discharged_fraction"] < 0.05, "LIGGGHTS itself should arch at K_JAM"
    assert ours["discharged_fraction"] < 0.05, ours["discharged_fraction"]
