"""dem: a Numba discrete-element engine for spheres (SI units throughout).

Public API::

    from dem import Simulation, Material, ContactLaw, PrescribedMotion, geometry, psd
    from dem import load_card, run_hopper_trial, HopperConfig, FillSpec, run_fill, run_anchor

Layers, each importing only those below it:

- ``dem.util``    errors, CPU threads, atomic file writes (no engine);
- ``dem.engine``  the simulation: state and facade, neighbour search, contact law, kernels,
                   walls and geometry, materials, particle sizes and packings, checkpoints;
- ``dem.io``      file formats: material cards, tool specs, VTK / npz snapshots, checkpoint files;
- ``dem.render``  the rasteriser and video writer;
- ``dem.trials``  lab trials and anchor runs built on the engine (hopper, orifice, bin fill,
                   anchor, pile, impact, bench), sharing ``dem.trials.common``;
- ``dem.cli``     the ``dem`` command.

The names above are imported lazily, so ``import dem.util.files`` does not load the engine.
"""
import os as _os

import numba as _numba

# Threading layer: Numba's default prefers TBB, whose thread pool leaked ~10 bytes per particle
# per time step here (numba 0.68, measured: +29 MB per 1000 steps with 3000 particles on 2
# threads; OpenMP and workqueue: flat). Prefer OpenMP unless the user chose a layer.
if "NUMBA_THREADING_LAYER" not in _os.environ and "NUMBA_THREADING_LAYER_PRIORITY" not in _os.environ:
    _numba.config.THREADING_LAYER_PRIORITY = ["omp", "workqueue", "tbb"]



def source_digest(package_dir: str | None = None) -> str:
    """Hash (16 hex digits) of every ``*.py`` under ``dem/`` (sub-folders included, by relative
    path): names the version of the engine's source."""
    import hashlib

    here = package_dir or _os.path.dirname(_os.path.abspath(__file__))
    names = []
    for folder, dirs, files in _os.walk(here):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        names += [_os.path.relpath(_os.path.join(folder, f), here) for f in files if f.endswith(".py")]
    digest = hashlib.sha1()
    for name in sorted(n.replace(_os.sep, "/") for n in names):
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

#: public name -> module that defines it (imported on first use)
_PUBLIC = {
    "Simulation": "dem.engine.simulation",
    "Material": "dem.engine.materials",
    "ContactLaw": "dem.engine.materials",
    "PrescribedMotion": "dem.engine.kinematics",
    "SimulationError": "dem.util.errors",
    "load_card": "dem.io.card",
    "Card": "dem.io.card",
    "load_tool_spec": "dem.io.tool_spec",
    "run_hopper_trial": "dem.trials.hopper",
    "HopperConfig": "dem.trials.hopper",
    "FillSpec": "dem.trials.fill",
    "run_fill": "dem.trials.fill",
    "load_bed": "dem.trials.bed",
    "run_anchor": "dem.trials.anchor",
    "AnchorConfig": "dem.trials.anchor",
}


#: public sub-modules, re-exported under their short names
_MODULES = {"geometry": "dem.engine.geometry", "psd": "dem.engine.psd"}


def __getattr__(name: str):
    import importlib
    if name in _MODULES:
        value = importlib.import_module(_MODULES[name])
    elif name in _PUBLIC:
        value = getattr(importlib.import_module(_PUBLIC[name]), name)
    else:
        raise AttributeError(f"module 'dem' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__():
    return sorted(list(globals()) + list(_PUBLIC) + list(_MODULES))


__all__ = ["Simulation", "Material", "ContactLaw", "PrescribedMotion", "SimulationError",
           "geometry", "psd", "load_card", "run_hopper_trial", "HopperConfig", "FillSpec", "run_fill",
           "run_anchor"]
__version__ = "0.1.0"
