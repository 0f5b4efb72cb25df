"""Studies of the APS controller: study files, the Dask engine, results dataset, reports"""

from setuptools import find_packages, setup

PACKAGE = "aps_study"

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
            "aps-cohort = aps_study.cohort:main",
            "aps-study = aps_study.cli:main",
        ],
    },
)
