"""APS bags: a recorder node writing rosbag2 (MCAP) bags, and the ``aps-bag`` tools."""
