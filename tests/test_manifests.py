"""Every import of every workspace package is declared in its package.xml.

A real ROS install resolves a package's dependencies from its manifest (rosdep for system and
PyPI packages, colcon for workspace packages), so a module imported but not declared is a
package that builds here, in our venv, and fails on a user's machine. This test parses every
Python file of every package (``ast``: top-level and function-local imports alike), maps each
imported top-level module to the key that provides it, and checks the key is a ``<depend>`` or
``<exec_depend>`` of that package.

Keys come from three places, each checked too:
- workspace packages (a ``package.xml`` under ``ros2_ws/src``, ``aps_offline`` included);
- ROS 2 packages the Jazzy wheels provide (``rclpy``, message packages);
- rosdep keys: those of ros/rosdistro's ``rosdep/python.yaml`` that we use, and the ones it lacks,
  which ``ros2_ws/rosdep.yaml`` defines (pip packages) for ``rosdep`` to read.
"""

from __future__ import annotations

import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "ros2_ws" / "src"
ROSDEP_FILE = ROOT / "ros2_ws" / "rosdep.yaml"

# Imported top-level module -> the key that provides it.
ROS_PACKAGES = {
    "rclpy", "std_msgs", "builtin_interfaces", "diagnostic_msgs", "lifecycle_msgs",
    "rosgraph_msgs", "rcl_interfaces", "std_srvs", "launch", "launch_ros",
}
# rosdep keys present in ros/rosdistro rosdep/python.yaml (checked 2026-12-21).
ROSDISTRO_KEYS = {
    "numpy": "python3-numpy",
    "scipy": "python3-scipy",
    "yaml": "python3-yaml",
    "matplotlib": "python3-matplotlib",
    "mpl_toolkits": "python3-matplotlib",
    "pandas": "python3-pandas",
    "tqdm": "python3-tqdm",
    "cvxpy": "python3-cvxpy-pip",
    "websockets": "python3-websockets",
    "rosbags": "python3-rosbags-pip",
    "psutil": "python3-psutil",
    "mcap_ros2": "mcap-ros2-support",
}
# Modules whose keys only our rosdep.yaml defines: module -> key.
OWN_KEYS = {
    "mcap": "python3-mcap-pip",
    "clarabel": "python3-clarabel-pip",
    "daqp": "python3-daqp-pip",
    "highspy": "python3-highspy-pip",
    "simglucose": "python3-simglucose-pip",
    "dask": "python3-dask-distributed-pip",
    "distributed": "python3-dask-distributed-pip",
    "pyarrow": "python3-pyarrow-pip",
    "foxglove": "python3-foxglove-sdk-pip",
    "polytope": "python3-polytope-pip",
    "zstandard": "python3-zstandard-pip",
    "lz4": "python3-lz4-pip",
}
# Build tooling every ament_python package's setup.py imports (not a runtime dependency).
BUILD_ONLY = {"setuptools"}


def package_dirs() -> dict[str, Path]:
    """Package name -> directory of every package colcon finds under ros2_ws/src."""
    found = {}
    for xml in sorted(SRC.glob("*/package.xml")):
        found[ET.parse(xml).getroot().findtext("name")] = xml.parent
    return found


def build_type(pkg_dir: Path) -> str:
    return ET.parse(pkg_dir / "package.xml").getroot().findtext("export/build_type")


def declared(pkg_dir: Path) -> set[str]:
    root = ET.parse(pkg_dir / "package.xml").getroot()
    tags = ("depend", "exec_depend")
    return {el.text.strip() for tag in tags for el in root.iter(tag) if el.text}


def python_files(name: str, pkg_dir: Path) -> list[Path]:
    """The package's modules (its import package) and its setup.py; not its tests."""
    candidates = [pkg_dir / name, pkg_dir / "src" / name]
    files = [f for c in candidates if c.is_dir() for f in sorted(c.rglob("*.py"))]
    launch = pkg_dir / "launch"
    if launch.is_dir():
        files += sorted(launch.rglob("*.py"))
    return files


def imported_modules(path: Path) -> set[str]:
    """Top-level names of every absolute import in ``path``."""
    tree = ast.parse(path.read_text(), filename=str(path))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


def key_for(module: str, workspace: set[str]) -> str | None:
    if module in workspace or module in ROS_PACKAGES:
        return module
    return ROSDISTRO_KEYS.get(module) or OWN_KEYS.get(module)


PACKAGES = package_dirs()
# Interface packages (ament_cmake) hold no Python of their own.
PYTHON_PACKAGES = sorted(n for n, d in PACKAGES.items() if build_type(d) == "ament_python")


def test_the_workspace_has_every_package_including_the_offline_library():
    assert "aps_offline" in PACKAGES, "aps_offline is not a workspace package colcon builds"
    assert len(PACKAGES) >= 12


@pytest.mark.parametrize("name", PYTHON_PACKAGES)
def test_every_import_is_declared(name):
    pkg_dir = PACKAGES[name]
    files = python_files(name, pkg_dir)
    assert files, f"{name}: no Python modules found"
    deps = declared(pkg_dir)
    stdlib = set(sys.stdlib_module_names)
    missing, unknown = set(), set()
    for f in files:
        for module in imported_modules(f) - stdlib - BUILD_ONLY - {name, "__future__"}:
            key = key_for(module, set(PACKAGES))
            if key is None:
                unknown.add(f"{module} ({f.relative_to(ROOT)})")
            elif key not in deps:
                missing.add(f"{key} (import {module} in {f.relative_to(ROOT)})")
    assert not unknown, f"{name}: imports with no known rosdep key: {sorted(unknown)}"
    assert not missing, f"{name}: package.xml does not declare {sorted(missing)}"


def test_own_rosdep_keys_are_defined_as_pip_packages():
    """Every key our manifests use that rosdistro lacks is defined in ros2_ws/rosdep.yaml."""
    rules = yaml.safe_load(ROSDEP_FILE.read_text())
    used = set().union(*(declared(d) for d in PACKAGES.values()))
    for key in set(OWN_KEYS.values()) & used:
        assert key in rules, f"{key} used in a package.xml but not defined in {ROSDEP_FILE.name}"
        pip = rules[key]["debian"]["pip"]["packages"]
        assert pip and all(isinstance(p, str) for p in pip), key
    requirements = (ROOT / "requirements.txt").read_text().lower().replace("_", "-")
    for key, rule in rules.items():
        for pip_name in rule["debian"]["pip"]["packages"]:
            assert pip_name.lower() in requirements, f"{key}: {pip_name} not in requirements.txt"


def test_a_planted_undeclared_import_is_found(tmp_path):
    """The scanner sees function-local imports (the way several modules import lazily)."""
    src = tmp_path / "m.py"
    src.write_text("import os\n\ndef f():\n    from scipy.linalg import solve\n    import aps_bag.cli\n")
    assert imported_modules(src) == {"os", "scipy", "aps_bag"}
