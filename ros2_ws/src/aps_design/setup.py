"""Per-patient model identification on simglucose and clinical C-infinity/alpha design"""

from setuptools import find_packages, setup

PACKAGE = "aps_design"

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
            "aps-design = aps_design.cli:main",
        ],
    },
)
