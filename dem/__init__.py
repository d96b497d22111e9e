"""dem: a Numba discrete-element engine for spheres (SI units throughout).

Public API::

    from dem import Simulation, Material, ContactLaw, PrescribedMotion, geometry, psd
"""
from . import geometry, psd
from .errors import SimulationError
from .kinematics import PrescribedMotion
from .materials import ContactLaw, Material
from .simulation import Simulation

__all__ = ["Simulation", "Material", "ContactLaw", "PrescribedMotion", "SimulationError",
           "geometry", "psd"]
__version__ = "0.1.0"
