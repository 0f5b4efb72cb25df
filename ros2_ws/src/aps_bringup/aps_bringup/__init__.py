"""Bring-up of the APS node graph: the launch harness, the monitor and the ``aps-run`` CLI."""
