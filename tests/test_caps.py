"""The two ways of writing the Coulomb and rolling caps (``ContactLaw.caps``, card
``contact.caps``): the engine's ("elastic") and LIGGGHTS 3.8's ("liggghts",
``studies/liggghts_anchor/``), checked on one contact against their closed forms."""
from __future__ import annotations

import math

import pytest

from dem.engine.contact import contact_law, law_row
from dem.engine.materials import ContactLaw, Material, pair_table
from dem.io.card import card_from_dict, load_card

E, NU, RHO, R = 5e6, 0.3, 2500.0, 0.002
MU, MU_R = 0.5, 0.4


def _law(caps):
    mats = [Material("s", density=RHO, youngs=E, poisson=NU)]
    law = ContactLaw("hertz", restitution=0.4, friction=MU, rolling_friction=MU_R, caps=caps)
    return law_row(pair_table(mats, {(0, 0): law}), 0, 0)


def _contact(caps, vn, spin, slide):
    """A sphere pair (R* = R/2) at overlap 1e-5 m approaching at ``-vn`` (m/s), spinning about y at
    ``spin`` rad/s and sliding along x at ``slide`` m/s, with spring histories that have grown
    past both caps. Returns (fn, |Ft|, |M_r|, fn_elastic)."""
    r_eff, m_eff, delta, dt = R / 2, RHO * 4 / 3 * math.pi * R**3 / 2, 1e-5, 1e-6
    out = contact_law(_law(caps), delta, 0.0, 0.0, 1.0, slide, 0.0, -vn, 0.0, spin, 0.0, r_eff,
                      1.0 / (2 * R), m_eff, dt, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0)
    e_star = E / (2 * (1 - NU**2))
    fn_el = 4 / 3 * e_star * math.sqrt(r_eff) * delta**1.5
    return out[0], math.hypot(out[1], out[2]), math.hypot(out[4], out[5]), fn_el


@pytest.mark.parametrize("caps", ["elastic", "liggghts"])
def test_caps_on_an_approaching_sliding_rolling_contact(caps):
    fn, ft, mr, fn_el = _contact(caps, vn=0.05, spin=50.0, slide=0.1)
    assert fn > 1.2 * fn_el                      # the dashpot adds to the elastic force
    assert ft == pytest.approx(MU * fn, rel=1e-9)      # both: sliding at mu Fn (Fn > 0)
    expected = MU_R * (R / 2) * (fn if caps == "liggghts" else fn_el)
    assert mr == pytest.approx(expected, rel=1e-9)


def test_liggghts_caps_keep_friction_while_the_dashpot_pulls():
    """Separating fast, Fn < 0: ours caps friction at mu max(Fn, 0) = 0, LIGGGHTS at mu |Fn|."""
    fn_e, ft_e, _, _ = _contact("elastic", vn=-2.0, spin=0.0, slide=0.1)
    fn_l, ft_l, _, _ = _contact("liggghts", vn=-2.0, spin=0.0, slide=0.1)
    assert fn_e == fn_l < 0
    assert ft_e == 0.0
    assert ft_l == pytest.approx(MU * abs(fn_l), rel=1e-9)


def test_card_caps_field():
    d = load_card(None).data
    d["contact"]["caps"] = "liggghts"
    card = card_from_dict(d)
    assert card.contact_law().caps == "liggghts" and card.surface_law("wall").caps == "liggghts"
    assert load_card(None).contact_law().caps == "elastic"
    d["contact"]["caps"] = "pfc"
    with pytest.raises(ValueError, match="contact.caps must be one of elastic, liggghts"):
        card_from_dict(d)
    with pytest.raises(ValueError, match="caps must be one of"):
        ContactLaw("linear", kn=1e3, ks=1e3, caps="pfc")
