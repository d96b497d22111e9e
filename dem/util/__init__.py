"""Utilities under the engine: errors and input checks, CPU threads, atomic file writes."""
