"""A fill that jams by chance must not reject a parameter set: with flow_votes > 1 the flow
outcome is the majority of up to ``flow_votes`` fills (calib.simulate), decided as early as
possible."""
import pytest

from calib.fit import trial as sim_mod
from calib.fit.trial import SimConfig
from calib.fit.targets import TargetSet as Targets


def _fake_seed(outcomes, calls):
    def one_seed(card, targets, cfg, seed, frame_path, times):
        calls.append((seed, frame_path))
        flowed = outcomes[seed]
        return {"seed": seed, "flowed": flowed, "discharged_fraction": 1.0 if flowed else 0.0,
                "vision_deg": 30.0 if flowed else None, "geometric_deg": 29.5 if flowed else None}
    return one_seed


@pytest.mark.parametrize("votes, outcomes, seeds_run, flowed", [
    (3, [False, True, True], [0, 1, 2], True),      # first fill jammed by chance: the majority flows
    (3, [False, False, True], [0, 1], False),       # two jams of three: decided after two fills
    (3, [False, True, False], [0, 1, 2], False),
    (5, [False, False, True, True, True], [0, 1, 2, 3, 4], True),  # the demo's true card, seeds 0-4
    (5, [False, False, False, True, True], [0, 1, 2], False),
])
def test_majority_of_fills_decides_the_flow(monkeypatch, votes, outcomes, seeds_run, flowed):
    calls = []
    monkeypatch.setattr(sim_mod, "_one_seed", _fake_seed(outcomes, calls))
    monkeypatch.setattr(sim_mod, "_noflow", lambda *a: {"noflow_flowed": True})  # stop after the vote
    targets = Targets(repose_deg=30.0, no_flow_opening_m=0.013)
    rec = sim_mod.simulate(None, targets, SimConfig(scale="quick", seed=0, repeats=3,
                                                                    flow_votes=votes), "frame.png")
    assert [c[0] for c in calls] == seeds_run
    assert rec["flowed"] is flowed and rec["n_seeds"] == len(seeds_run)
    # the frame goes to the first fill and, while none has flowed, to the next ones
    first_flow = next((k for k, o in enumerate(outcomes[:len(seeds_run)]) if o), None)
    for k, (_, frame) in enumerate(calls):
        assert (frame == "frame.png") is (first_flow is None or k <= first_flow)


def test_one_vote_keeps_the_single_fill_verdict(monkeypatch):
    calls = []
    monkeypatch.setattr(sim_mod, "_one_seed", _fake_seed([False, True, True], calls))
    rec = sim_mod.simulate(None, Targets(repose_deg=30.0), SimConfig(scale="quick", repeats=1,
                                                                     flow_votes=1), None)
    assert rec["flowed"] is False and len(calls) == 1
