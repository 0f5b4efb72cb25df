"""The setup.py that colcon's ament_python build needs; the metadata is in pyproject.toml.

`pip install -e offline` reads pyproject.toml (this file adds only the ament index marker and the
manifest, which a pip install does not need but does no harm); `colcon build` in ros2_ws finds
this package through the ros2_ws/src/aps_offline link and installs it like the other packages,
with `aps-offline` under lib/aps_offline for `ros2 run aps_offline aps-offline`.
"""

from setuptools import setup

PACKAGE = "aps_offline"

setup(
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
    ],
)
