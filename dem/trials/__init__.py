"""Lab trials and anchor runs on the engine (SI units). One job per module:

- ``common``           what the trials share: choice and scale checks, card laws, rest tests,
                       lattice and cache helpers;
- ``hopper``           the hopper trial (:class:`HopperConfig`, ``run_hopper_trial``), with
  ``hopper_geometry`` (geometry, walls, rough floor), ``hopper_fill`` (the cached settled fill)
  and ``hopper_output`` (``HopperResult``, film, output files);
- ``orifice``          the flat-bottomed container discharge (``OrificeConfig``, ``Grains``);
- ``fill``             the layered bin fill (``FillSpec``, ``run_fill``); ``bed`` its bed files,
                       contact state, height maps and the simulation of a bed;
- ``anchor``           the anchor run (``AnchorConfig``, ``run_anchor``), ``active_zone`` its
                       optional active zone;
- ``pile``, ``impact``, ``bench``, ``repose``: the demonstration pile, single-contact impacts,
  the throughput benchmark and the repose-angle measures.
"""
