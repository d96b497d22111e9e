"""Contact force laws as compiled kernels, shared by particle-particle and particle-wall contacts.

One small module per sub-model (in the manner of LAMMPS' ``pair granular`` sub-models), composed
by :func:`~dem.engine.contact.law.contact_law`: :mod:`.normal` (elastic force and dashpot),
:mod:`.tangential` (spring history, Coulomb cap), :mod:`.rolling`, :mod:`.cohesion` (SJKR),
:mod:`.bond`; :mod:`.history` rotates a history vector into the tangent plane. All are
``inline="always"``: they compile into the caller's loop as one expression, so splitting them
changes no bit and keeps the law pass vectorised.

Conventions (all SI): ``n`` is the unit normal pointing from the partner (particle j or wall)
towards particle i; ``delta`` is the overlap (m, > 0 when touching); ``v`` is the velocity of
i's contact point relative to the partner's (m/s); ``w`` is omega_i - omega_partner (rad/s).
The kernel returns the normal force on i along n (positive = repulsive), the tangential force on i
and the rolling moment on i; the caller applies the reactions to the partner.

Sub-models, one module each:
* normal elastic: linear ``kn delta`` or Hertz ``4/3 E* sqrt(R*) delta^(3/2)``;
* normal dashpot: linear ``2 zeta sqrt(m* kn) v_n``, Hertz ``alpha sqrt(m* K) delta^(1/4) v_n``;
  the dashpot is not clipped (the total normal force may pull slightly at the end of a contact,
  which is what the closed-form restitution assumes);
* tangential: spring history xi kept in the current tangent plane (projected and rescaled to its
  old length each step), ``Ft = -kt xi - ct v_t`` with kt = ks (linear) or 8 G* sqrt(R* delta)
  (Mindlin no-slip); Coulomb cap |Ft| <= mu * max(Fn, 0), on which xi is rescaled (slip);
* rolling resistance, elastic-plastic spring (PFC rrlinear / LIGGGHTS epsd2): moment history
  M_r += -k_r w_t dt with k_r = kt R*^2, capped at mu_r R* Fn_elastic; or constant directional
  torque (LIGGGHTS cdt): M_r = -mu_r R* Fn_elastic w_t / |w_t|, no history;
* SJKR cohesion (LIGGGHTS ``cohesion sjkr``): an attraction ``k_coh A`` while touching (re-forms
  on every contact), A the area of the circle where the two surfaces cut: with d = Ri + Rj - delta,
  ``A = pi/(4 d^2) (d+Ri+Rj)(d+Ri-Rj)(d-Ri+Rj)(Ri+Rj-d)``, computed as :func:`sjkr_area` from
  R* and u = 1/(Ri + Rj); a wall is u = 0 (Rj infinite): ``A = pi delta (2 R - delta)``;
  small overlaps give ``2 pi R* delta``;
* contact bond (linear model): while intact the normal spring also carries tension about the
  installation overlap ``ref`` (<= 0 for bonds installed across a small gap), the shear spring has
  no slip; the bond breaks for good when the tension exceeds ``bond_tensile_N`` or the shear force
  exceeds ``bond_shear_N``; the contact then continues as an ordinary frictional one.
"""
from dem.engine.contact.bond import BOND_BROKEN, BOND_INTACT, BOND_NONE
from dem.engine.contact.cohesion import sjkr_area
from dem.engine.contact.law import LAW_COLS, LAW_SIZE, contact_law, law_row

__all__ = ["BOND_NONE", "BOND_INTACT", "BOND_BROKEN", "LAW_COLS", "LAW_SIZE", "contact_law",
           "law_row", "sjkr_area"]
