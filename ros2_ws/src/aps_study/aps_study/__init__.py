"""Studies of the APS controller (aps-study, aps-cohort)."""
