"""Minimum time to goal (the physical limit) per initial state."""
