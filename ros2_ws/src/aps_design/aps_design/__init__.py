"""Per-patient identification and clinical set design (no ROS)."""
