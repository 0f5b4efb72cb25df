"""Launch harness, run CLI and parameter files of the APS node graph"""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "aps_bringup"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["fastdds_discovery.xml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/config", glob("config/*.yaml")),
        ("share/" + PACKAGE + "/launch", glob("launch/*.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,  # fastdds_discovery.xml is read from the package directory
    description=__doc__,
    license="MIT",
    entry_points={
        "console_scripts": [
            "aps-run = aps_bringup.run:main",
            "aps-container = aps_bringup.container:main",
            "aps-start = aps_bringup.supervisor:main",
        ],
    },
)
