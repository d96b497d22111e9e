"""Single-contact impact experiments (sphere on a rigid wall, or two identical spheres).

This is the engine's contact law exposed for verification (Chung & Ooi 2011 benchmarks) and
outside checks. The sphere approaches along -z at the normal speed ``vn`` (for two spheres, each
moves at vn/2, so vn is the relative approach speed) with tangential speed ``vt`` along +x and
initial spin ``omega`` about +y; gravity is off. The run starts at first touch and stops once the
surfaces have separated. Contact start/end times are interpolated between steps.

Sign convention of the reported spin: ``rebound_omega_rad_s`` is the spin about t x n
(t = +x the tangential direction, n = +z the normal), i.e. Chung & Ooi's sign, in which a sphere
that slides forward and starts to roll forward gets a negative spin.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from dem.engine import geometry as geo
from dem.engine.materials import ContactLaw, Material, effective_moduli
from dem.util.errors import require_positive
from dem.engine.simulation import Simulation


@dataclass
class ImpactResult:
    model: str
    target: str
    contact_duration_s: float
    max_overlap_m: float
    max_normal_force_N: float
    restitution: float
    incident_vt_m_s: float
    rebound_vt_m_s: float
    tangential_restitution: float | None
    rebound_omega_rad_s: float
    dt_s: float
    steps: int

    def to_dict(self) -> dict:
        return asdict(self)


def estimated_contact_time(model, target, radius, density, youngs, poisson, kn, vn) -> float:
    """Elastic contact duration (s) from the closed forms (Hertz or linear)."""
    m = density * 4.0 / 3.0 * math.pi * radius**3
    m_eff = m if target == "wall" else 0.5 * m
    if model == "linear":
        return math.pi * math.sqrt(m_eff / kn)
    sphere = Material("s", density=density, youngs=youngs, poisson=poisson)
    other = Material("w", rigid=True) if target == "wall" else sphere
    e_star, _ = effective_moduli(sphere, other)
    r_eff = radius if target == "wall" else 0.5 * radius
    return 2.868 * (m_eff**2 / (r_eff * e_star**2 * vn)) ** 0.2


def run_impact(model: str = "hertz", target: str = "wall", radius: float = 0.01,
               density: float = 2500.0, youngs: float | None = None, poisson: float = 0.3,
               kn: float | None = None, ks: float | None = None, restitution: float = 1.0,
               friction: float = 0.0, vn: float = 1.0, vt: float = 0.0, omega: float = 0.0,
               steps_per_contact: int = 2000) -> ImpactResult:
    require_positive("radius", radius, "m")
    require_positive("density", density, "kg/m3")
    if model not in ("hertz", "linear"):
        raise ValueError(f"model must be 'hertz' or 'linear', got {model!r}")
    if target not in ("wall", "sphere"):
        raise ValueError(f"target must be 'wall' or 'sphere', got {target!r}")
    if not (vn > 0 and math.isfinite(vn)):
        raise ValueError(f"vn must be a finite number > 0 m/s, got {vn}")
    if not (math.isfinite(vt) and math.isfinite(omega)):
        raise ValueError("vt and omega must be finite")
    if int(steps_per_contact) < 20:
        raise ValueError(f"steps_per_contact must be >= 20, got {steps_per_contact}")
    if model == "hertz" and youngs is None:
        raise ValueError("youngs (Pa) is required for the hertz model")
    if model == "linear" and (kn is None or ks is None):
        raise ValueError("kn and ks (N/m) are required for the linear model")
    sphere = Material("sphere", density=density, youngs=youngs, poisson=poisson)
    law = ContactLaw(model, kn=kn, ks=ks, restitution=restitution, friction=friction)
    t_c = estimated_contact_time(model, target, radius, density, youngs, poisson, kn, vn)
    dt = t_c / int(steps_per_contact)
    # the sphere travels vt * t_c sideways during the contact: size the box for it
    span = 4.0 * radius + abs(vt) * t_c * 4.0 + radius * abs(omega) * t_c * 4.0
    sim = Simulation((-span, -span, -span), (span, span, span), gravity=(0.0, 0.0, 0.0),
                     dt=dt, record_every=1, skin=0.5 * radius, threads=1)
    s = sim.add_material(sphere)
    sim.set_contact(s, s, law)
    if target == "wall":
        w = sim.add_material(Material("wall", rigid=True, youngs=None, poisson=poisson))
        sim.set_contact(s, w, law)
        sim.walls.add(geo.PLANE, geo.plane_row((0.0, 0.0, 0.0), (0.0, 0.0, 1.0)), w)
        sim.add_particles([[0.0, 0.0, radius]], [radius], s, velocities=[[vt, 0.0, -vn]],
                          omegas=[[0.0, omega, 0.0]])
    else:
        sim.add_particles([[0.0, 0.0, radius], [0.0, 0.0, -radius]], [radius, radius], s,
                          velocities=[[0.5 * vt, 0.0, -0.5 * vn], [-0.5 * vt, 0.0, 0.5 * vn]],
                          omegas=[[0.0, omega, 0.0], [0.0, -omega, 0.0]], check_overlap=False)

    def overlap() -> float:
        if target == "wall":
            return radius - sim.pos[0, 2]
        return 2.0 * radius - float(np.linalg.norm(sim.pos[0] - sim.pos[1]))

    def normal_force() -> float:
        if target == "wall":
            return float(sim.force[0, 2])
        d = sim.pos[0] - sim.pos[1]
        return float(sim.force[0] @ (d / np.linalg.norm(d)))

    def rel_vn() -> float:
        return float(sim.vel[0, 2] - (0.0 if target == "wall" else sim.vel[1, 2]))

    v_in = rel_vn()
    state = {"max_delta": 0.0, "max_f": 0.0, "prev": 0.0, "t_end": None}

    def watch(_sim) -> bool:
        d = overlap()
        state["max_delta"] = max(state["max_delta"], d)
        state["max_f"] = max(state["max_f"], normal_force())
        if d <= 0.0 and state["max_delta"] > 0.0:
            prev = state["prev"]
            frac = prev / (prev - d) if prev > d else 1.0
            state["t_end"] = sim.time - sim.dt + frac * sim.dt
            return True
        state["prev"] = d
        return False

    sim.run(steps=50 * int(steps_per_contact), callback=watch)
    if state["t_end"] is None:
        raise RuntimeError("the contact did not end within 50 estimated contact times")
    # the step that detected the separation ended with a force evaluation at the separated
    # position (zero) and its closing half kick: the rebound velocities are complete
    e = rel_vn() / -v_in if v_in != 0 else float("nan")
    vt_out = float(sim.vel[0, 0])
    vt_in = vt if target == "wall" else 0.5 * vt
    return ImpactResult(model, target, state["t_end"], state["max_delta"], state["max_f"], e,
                        vt_in, vt_out, (vt_out / vt_in) if vt_in != 0 else None,
                        -float(sim.omg[0, 1]), dt, sim.step)
