"""What a fit or a worker is asked to do: one object each, built from the command line or in code.

Units: openings in m, tolerances in deg, times in s. :meth:`FitConfig.check` raises
:class:`calib.errors.MeasurementError` naming the option and its allowed range.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields

from calib.errors import MeasurementError

__all__ = ["FitConfig", "WorkerConfig", "DEFAULT_TRIALS", "DEFAULT_TIMEOUT_S", "SAMPLERS", "SCALES"]

DEFAULT_TRIALS = 40
#: stop starting trials after this (s): the last trial still runs (paper trials took up to 465 s,
#: quick up to ~50 s on 2 cores, 2026-12-12), so the whole fit stays within 60 and 10 min
DEFAULT_TIMEOUT_S = {"paper": 2700.0, "quick": 540.0}
SAMPLERS = ("tpe", "cmaes", "random")
SCALES = ("paper", "quick")


@dataclass
class _StudyAccess:
    """Where the study lives and how trials are run and watched (shared by fit and worker)."""
    storage: str | None = None        #: optuna RDB URL; None = sqlite:///calibration.db
    study: str | None = None          #: study name; None = derived (fit) or the only one (worker)
    trials: int | None = None         #: finished trials the study should hold; None = default
    timeout_s: float | None = None    #: stop starting trials after this; None = per-scale default
    heartbeat_s: int = 30             #: trial heartbeat interval
    grace_s: int | None = None        #: heartbeat grace period; None = 2 x heartbeat
    quiet: bool = False
    json: bool = False                #: print the result as JSON on stdout (progress on stderr)

    def _check_access(self) -> None:
        if self.trials is not None and self.trials < 1:
            raise MeasurementError(f"--trials must be >= 1, got {self.trials}")
        if self.timeout_s is not None and self.timeout_s <= 0:
            raise MeasurementError(f"--timeout must be > 0 s, got {self.timeout_s}")
        if self.heartbeat_s < 1:
            raise MeasurementError(f"--heartbeat must be >= 1 s, got {self.heartbeat_s}")

    @classmethod
    def from_namespace(cls, ns):
        """From an argparse Namespace (flag names as in ``calib fit --help``)."""
        rename = {"timeout_s": "timeout", "heartbeat_s": "heartbeat", "grace_s": "grace",
                  "targets_file": "targets", "targets": "target", "params": "param"}
        kw = {}
        for f in fields(cls):
            key = rename.get(f.name, f.name)
            if hasattr(ns, key):
                kw[f.name] = getattr(ns, key)
        return cls(**kw)


@dataclass
class FitConfig(_StudyAccess):
    """``calib fit``: targets from a film and/or given values, the search, the trial settings."""
    video: str | None = None              #: hopper-test video; the targets are measured on it
    targets: list = field(default_factory=list)   #: "NAME=V[+-TOL]" strings
    targets_file: str | None = None       #: targets from a JSON file
    opening: float = 0.032                #: outlet at which it flowed (m)
    no_flow_opening: float | None = None  #: outlet at which it did not flow (m)
    tolerance: float = 1.0                #: base tolerance on the repose angle (deg)
    card_in: str | None = None            #: input card; None = beside the video, else the seed card
    card_out: str | None = None           #: where to write the fitted card
    scale: str = "paper"
    seed: int = 0
    repeats: int = 3                      #: fills averaged for promising trials
    flow_votes: int = 5                   #: fills that vote on "flows" when the first one jams (odd)
    sampler: str = "tpe"
    params: list = field(default_factory=list)    #: "NAME=LO:HI[:log]" or "NAME=fixed"
    rolling: bool = False                 #: also search the rolling resistance
    model: str = "bonded"                 #: search-space preset (calib.fit.space.MODELS)
    no_reach_check: bool = False          #: skip the corner trials before the study (calib.fit.reach)
    enqueue: list = field(default_factory=list)   #: cards whose contact values are tried first
    charge_mass_kg: float | None = None   #: mass weighed into the hopper (kg): a mean-rate target

    def check(self) -> "FitConfig":
        self._check_access()
        if self.repeats < 1:
            raise MeasurementError(f"--repeats must be >= 1, got {self.repeats}")
        if self.flow_votes < 1 or self.flow_votes % 2 == 0:
            raise MeasurementError(f"--flow-votes must be an odd number >= 1, got {self.flow_votes}")
        if self.scale not in SCALES:
            raise MeasurementError(f"--scale must be one of {', '.join(SCALES)}, got {self.scale!r}")
        if self.sampler not in SAMPLERS:
            raise MeasurementError(f"--sampler must be one of {', '.join(SAMPLERS)}, got {self.sampler!r}")
        from calib.fit.space import MODELS

        if self.model not in MODELS:
            raise MeasurementError(f"--model must be one of {', '.join(MODELS)}, got {self.model!r}")
        if self.tolerance <= 0:
            raise MeasurementError(f"--tolerance must be > 0 deg, got {self.tolerance}")
        return self

    def budget(self) -> int:
        return self.trials or DEFAULT_TRIALS

    def timeout(self) -> float:
        return self.timeout_s if self.timeout_s is not None else DEFAULT_TIMEOUT_S[self.scale]


@dataclass
class WorkerConfig(_StudyAccess):
    """``calib worker``: join a study in a shared storage and run its trials."""
    seed: int | None = None               #: sampler seed; None = from the process id

    def check(self) -> "WorkerConfig":
        self._check_access()
        return self
