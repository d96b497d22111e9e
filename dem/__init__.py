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



def source_digest(package_dir: str | None = None) -> str:
    """Hash (16 hex digits) of every ``dem/*.py``: names the version of the engine's source."""
    import hashlib

    here = package_dir or _os.path.dirname(_os.path.abspath(__file__))
    digest = hashlib.sha1()
    for name in sorted(n for n in _os.listdir(here) if n.endswith(".py")):
        with open(_os.path.join(here, name), "rb") as f:
            digest.update(name.encode() + b"\0" + f.read())
    return digest.hexdigest()[:16]


#: the engine source's hash; results cached on disk (compiled kernels, hopper fills) are keyed on
#: it, so no cache made by another version of the engine is ever reused
SOURCE_DIGEST = source_digest()


def _kernel_cache_dir(package_dir: str | None = None) -> str:
    """Numba's on-disk cache, one folder per version of this package's source.

    Numba keys a cached function on its own file only: a kernel that inlines a function from
    another module (kernels.py inlines contact.py) kept running the stale machine code after that
    module changed. A folder named by the hash of every ``dem/*.py`` makes any source change
    compile afresh. Inside ``NUMBA_CACHE_DIR`` when the user set one, else
    ``~/.cache/regolith-anchor/numba``."""
    digest = SOURCE_DIGEST if package_dir is None else source_digest(package_dir)
    base = _os.environ.get("NUMBA_CACHE_DIR") or _os.path.join(
        _os.path.expanduser("~"), ".cache", "regolith-anchor", "numba")
    return _os.path.join(base, "dem-" + digest)


_numba.config.CACHE_DIR = _kernel_cache_dir()

from . import geometry, psd  # noqa: E402
from .errors import SimulationError  # noqa: E402
from .kinematics import PrescribedMotion  # noqa: E402
from .materials import ContactLaw, Material  # noqa: E402
from .simulation import Simulation  # noqa: E402

__all__ = ["Simulation", "Material", "ContactLaw", "PrescribedMotion", "SimulationError",
           "geometry", "psd"]
__version__ = "0.1.0"
