"""Foxglove live bridge and 3-D scene of the APS graph."""
