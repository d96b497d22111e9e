"""Lab trials and anchor runs on the engine: hopper, orifice, bin fill, anchor, pile, impact,
bench. What they share (card laws, stop tests, scales, caches) lives in ``common``."""
