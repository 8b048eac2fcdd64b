"""Scenes: what users run. Each is a small static configuration plus a run function."""
