"""The engine: simulation state and facade (:mod:`~dem.engine.simulation`), neighbour search,
contact law, compiled kernels, walls and geometry, materials, particle sizes and packings,
checkpoints. Imports nothing above :mod:`dem.util`."""
