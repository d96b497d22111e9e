"""What an effect is: a model extension with one magnitude, applied to a run's set-up.

A run's set-up (:class:`RunSetup`) is everything one simulated anchor test depends on: the card
(JSON object), the test spec (JSON object), contact values used only while the bed settles
(``fill_contact``), anchor-run options (``anchor``: e.g. local damping) and the bed's seed. An
:class:`Effect` turns a set-up and a magnitude into a new set-up; its ``baseline`` magnitude
leaves the set-up as it is.
"""
from __future__ import annotations

import copy
import json
from dataclasses import dataclass, field
from typing import Callable


@dataclass(frozen=True)
class RunSetup:
    card: dict
    test: dict
    fill_contact: dict = field(default_factory=dict)
    anchor: dict = field(default_factory=dict)
    seed: int = 0

    def key(self) -> str:
        """A stable digest of the set-up (the cache key of its run)."""
        import hashlib
        blob = json.dumps({"card": self.card, "test": self.test, "fill": self.fill_contact,
                           "anchor": self.anchor, "seed": self.seed}, sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:20]

    def bed_key(self) -> str:
        """What the bed depends on: the particle classes, the bin and layers, the contact law
        while settling, the seed (not the anchor motion or the tool)."""
        import hashlib
        test = {k: v for k, v in self.test.items() if k in ("bin_m", "layers")}
        contact = {**self.card["contact"], **self.fill_contact}
        blob = json.dumps({"classes": self.card["classes"], "contact": contact, "wall": self.card["wall"],
                           "test": test, "seed": self.seed}, sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:20]

    def replace(self, **kw) -> "RunSetup":
        d = {"card": self.card, "test": self.test, "fill_contact": self.fill_contact,
             "anchor": self.anchor, "seed": self.seed}
        d.update(kw)
        return RunSetup(**d)


@dataclass(frozen=True)
class Effect:
    """One unmodelled effect. ``apply(setup, magnitude) -> setup``; ``design(card)`` the two
    magnitudes its fingerprint runs use; ``bounds(card)`` the range a fit may use; ``scale``
    "linear" or "log" (how responses are interpolated between design points); ``discrete``: only
    the baseline and the design magnitudes exist (e.g. a tip is flat or round);
    ``changes_hopper``: whether the effect changes a hopper trial (then a fitted magnitude must
    keep the card's hopper targets met); ``needs_fill``: the bed must be filled again."""

    name: str
    unit: str
    description: str
    baseline: float
    apply: Callable
    design: Callable
    bounds: Callable
    scale: str = "linear"
    discrete: bool = False
    changes_hopper: bool = True
    needs_fill: bool = False
    applicable: Callable = lambda setup: None   # -> None or a reason it does not apply


def edit_card(card: dict, section: str, **values) -> dict:
    out = copy.deepcopy(card)
    out[section].update(values)
    return out
