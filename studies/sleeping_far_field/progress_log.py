"""Log a running anchor run's progress from its checkpoint, one JSON line each time the
checkpoint is rewritten (simulated time, step, sleeping grains, intact bonds, load):

    python studies/sleeping_far_field/progress_log.py OUT/anchor.ckpt > progress.jsonl
"""
import json
import os
import pickle
import sys
import time

p = sys.argv[1]
seen = None
while True:
    if os.path.exists(p):
        m = os.path.getmtime(p)
        if m != seen:
            seen = m
            time.sleep(3)
            try:
                st = pickle.load(open(p, 'rb'))['state']
                print(json.dumps({"wall_utc": time.strftime('%H:%M:%S', time.gmtime(m)), "mtime": m, "t_s": st['time'], "step": st['step'],
                                  "asleep": int(st['asleep'].sum()), "bonds_intact": int((st['bond_state'] == 1).sum()) if st['has_bonds'] else 0,
                                  "load1": os.getloadavg()[0]}), flush=True)
            except Exception as e:
                print("skip", e, flush=True)
    time.sleep(15)
