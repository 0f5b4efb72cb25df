"""Pieces shared by every APS node: topic names and QoS, the lockstep barrier, parameters."""
