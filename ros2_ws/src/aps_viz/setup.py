"""Foxglove live bridge of the APS graph and its 3-D scene"""

from setuptools import find_packages, setup

PACKAGE = "aps_viz"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    description=__doc__,
    license="MIT",
    entry_points={
        "console_scripts": [
            "bridge = aps_viz.bridge_node:main",
            "aps-viz-bridge = aps_viz.bridge_node:main",
            "aps-viz-snapshot = aps_viz.snapshot:main",
        ],
    },
)
