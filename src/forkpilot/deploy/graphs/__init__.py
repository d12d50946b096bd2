"""Graphs shipped by the deploy room (drive loop, hardware truck)."""
