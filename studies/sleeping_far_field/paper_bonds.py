"""Intact bonds on a paper bed over the first 0.05 s (9,750 steps) of the anchor run, with every
grain awake or with the sleeping far field (margin 5 cm), and the wall time of that window:

    python studies/sleeping_far_field/paper_bonds.py whole|sleep BED.npz   # one JSON line
"""
import json, sys, time
import numpy as np
from dem.io.card import load_card
from dem.io.test_spec import load_test_spec
from dem.trials import anchor as A
from dem.trials.bed import load_bed, height_map
from dem.trials.replay import anchor_config_for
from dem.engine.sleep import SleepPolicy
mode, bed_path = sys.argv[1], sys.argv[2]
if mode not in ("whole", "sleep"):
    raise SystemExit(f"mode must be whole or sleep, got {mode!r}")
card = load_card(None)
spec = load_test_spec("paper")
cfg = anchor_config_for(spec)
bed = load_bed(bed_path, card)
hm0 = height_map(bed.pos, bed.rad, bed.length, bed.width)[0]
_, _, motion, bounds = A.plan_motion(bed, cfg, hm0)
sim = A._new_anchor_sim(bed, card, spec.tool, cfg, motion, bounds[3], 2)
if mode == "sleep":
    sim.enable_sleeping(SleepPolicy(margin_m=0.05))
out = {"mode": mode, "installed": sim.anchor_bonds_installed}
t0 = time.time()
for k in range(5):
    sim.run(steps=1950)
    out[f"{sim.time:.3f}"] = [int(sim.bonds_intact), int(sim.asleep.sum()) if getattr(sim, "asleep", None) is not None else 0]
out["wall_s"] = time.time() - t0
print(json.dumps(out), flush=True)
