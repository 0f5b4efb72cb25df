"""Recorder node and aps-bag tools: rosbag2 (MCAP) bags of APS runs"""

from setuptools import find_packages, setup

PACKAGE = "aps_bag"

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
            "recorder = aps_bag.recorder_node:main",
            "aps-recorder = aps_bag.recorder_node:main",
            "aps-bag = aps_bag.cli:main",
        ],
    },
)
