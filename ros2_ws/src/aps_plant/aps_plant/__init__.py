"""Patient plant: the insulin-glucose model driven by a meal (disturbance) scenario."""
