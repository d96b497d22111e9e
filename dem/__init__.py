"""dem: a Numba discrete-element engine for spheres (SI units throughout).

Public API::

    from dem import Simulation, Material, ContactLaw, PrescribedMotion, geometry, psd
"""
import os as _os

import numba as _numba

# Threading layer: Numba's default prefers TBB, whose thread pool leaked ~10 bytes per particle
# per time step here (numba 0.68, measured: +29 MB per 1000 steps with 3000 particles on 2
# threads; OpenMP and workqueue: flat). Prefer OpenMP unless the user chose a layer.
if "NUMBA_THREADING_LAYER" not in _os.environ and "NUMBA_THREADING_LAYER_PRIORITY" not in _os.environ:
    _numba.config.THREADING_LAYER_PRIORITY = ["omp", "workqueue", "tbb"]

from . import geometry, psd  # noqa: E402
from .errors import SimulationError  # noqa: E402
from .kinematics import PrescribedMotion  # noqa: E402
from .materials import ContactLaw, Material  # noqa: E402
from .simulation import Simulation  # noqa: E402

__all__ = ["Simulation", "Material", "ContactLaw", "PrescribedMotion", "SimulationError",
           "geometry", "psd"]
__version__ = "0.1.0"
