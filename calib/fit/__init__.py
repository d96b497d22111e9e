"""The fit: targets from a film, the search space, one trial, the objective, the study storage
and the study itself (``calib fit`` / ``calib worker``)."""
