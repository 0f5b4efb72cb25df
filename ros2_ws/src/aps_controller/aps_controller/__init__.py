"""Self-triggered controller: the decision (``decision``) and its ROS node."""
