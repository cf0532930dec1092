"""A run: its config, goal sources, physics, stop rules, the closed loop, its record and ``simulate``."""
