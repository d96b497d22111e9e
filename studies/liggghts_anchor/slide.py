"""One sphere on a moving mesh plate, LIGGGHTS 3.8 against the engine (sliding friction and rolling
resistance on a moving wall, no cohesion): python studies/liggghts_anchor/slide.py 0.4"""
import os, shutil, subprocess, sys, tempfile
import numpy as np
HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..")); sys.path.insert(0, HERE)
from anchor_compare import write_stl
from dem import Simulation, Material, ContactLaw, PrescribedMotion, geometry as geo
mur = float(sys.argv[1])
tri = np.array([[[-0.04,-0.04,0],[0.04,-0.04,0],[0.04,0.04,0]],[[-0.04,-0.04,0],[0.04,0.04,0],[-0.04,0.04,0]]])
work = tempfile.mkdtemp()
write_stl(os.path.join(work, "plate.stl"), tri)
subprocess.run(["liggghts", "-in", os.path.join(HERE, "in.slide"), "-var", "MUR", repr(mur)], cwd=work,
               capture_output=True, check=True)
L = np.loadtxt(os.path.join(work, "slide.txt"), skiprows=1)
shutil.rmtree(work)
sim = Simulation((-0.05,-0.05,-0.01),(0.05,0.05,0.05), record_every=50, seed=0, threads=1)
g = sim.add_material(Material("g", density=2500, youngs=5e6, poisson=0.3))
w = sim.add_material(Material("w", rigid=True, youngs=5e6, poisson=0.3))
sim.set_contact(g,g,ContactLaw("hertz", restitution=0.4, friction=0.5, rolling_friction=0.4))
sim.set_contact(g,w,ContactLaw("hertz", restitution=0.4, friction=0.4, rolling_friction=mur))
T0 = 2500*2e-5
tool = sim.add_tool("p", PrescribedMotion([0, T0, T0+0.2], [[0,0,0],[0,0,0],[0.01,0,0]]))
sim.add_tool_primitive(tool, geo.TRIANGLE, geo.triangle_rows(tri), w, mesh=True)
sim.add_particles(np.array([[0,0,0.002]]), 0.002, g)
sim.set_time_step(2e-5)
out = []
def cb(s):
    out.append((s.step, s.vel[0,0], s.omg[0,1], s.pos[0,2], s.records[-1]["p_Fx_N"])); return False
sim.run(steps=2500); sim.run(steps=10000, callback=cb)
D = np.array(out)
for k in (0, 1, 2, 5, 10, 20, 50, 100, 150, 199):
    print("step %6d  LIG vx %.5f wy %8.3f fx %.3e | DEM vx %.5f wy %8.3f fx %.3e" % (L[k,0], L[k,1], L[k,2], L[k,4], D[k,1], D[k,2], D[k,4]))
