#!/usr/bin/env bash
# Build the ROS 2 workspace ros2_ws/ against the ROS 2 Jazzy wheels installed in <repo>/.venv.
#
#   bash tools/build_ros.sh            # build every package under ros2_ws/src
#
# Steps (see ../shared notes "ROS 2 Jazzy from PyPI wheels" for the traps):
#   1. Trap 1: the message wheels' exported CMake targets name include directories of the machine
#      that built the wheels (/opt/python/...). Rewrite them to this interpreter's include dir and
#      numpy's include dir. Idempotent: files already fixed are not touched.
#   2. colcon build (no --symlink-install) of all packages under ros2_ws/src, with
#      CMAKE_PREFIX_PATH and AMENT_PREFIX_PATH set to the venv and the venv's Python and colcon.
#      Result: ros2_ws/install/<pkg>/..., the layout `ros2 run` expects.
#   3. Interface packages (ament_cmake packages whose CMakeLists.txt calls
#      rosidl_generate_interfaces) are also installed, from colcon's build of them, into the venv
#      prefix itself, so that `.venv/bin/python -c 'from aps_msgs.msg import CgmMeasurement'`
#      works with no environment variables. Set APS_VENV_INSTALL=0 to skip this step.
#
# Runtime: `source tools/ros_env.sh` for the install tree (what nodes and `ros2 run` use); the
# plain venv Python for message types only.
#
# Environment overrides: VENV (default <repo>/.venv), APS_VENV_INSTALL (default 1),
# COLCON_EXTRA_ARGS (extra arguments appended to `colcon build`), APS_BUILD_JOBS (parallel
# compiles of a CMake package, default the number of cores).
set -euo pipefail

REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${VENV:-$REPO/.venv}"
VPY="$VENV/bin/python"
WS="$REPO/ros2_ws"
APS_VENV_INSTALL="${APS_VENV_INSTALL:-1}"

log() { printf '[build_ros] %s\n' "$*"; }
die() { printf '[build_ros] ERROR: %s\n' "$*" >&2; exit 1; }

[[ -x "$VPY" ]] || die "no Python at $VPY; run 'make venv' first"
[[ -x "$VENV/bin/colcon" ]] || die "no colcon in $VENV/bin; run 'make venv' first"
command -v cmake >/dev/null || die "cmake not found on PATH"

# ---------------------------------------------------------------------------------------------
# 1. Trap 1: rewrite the wheel build machine's include paths.
# ---------------------------------------------------------------------------------------------
PY_INC="$("$VPY" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')"
NP_INC="$("$VPY" -c 'import numpy; print(numpy.get_include())')"
[[ -f "$PY_INC/Python.h" ]] || die "Python.h not found in $PY_INC (install the Python headers)"
[[ -d "$NP_INC" ]] || die "numpy include dir $NP_INC does not exist"

shopt -s nullglob
exports=("$VENV"/share/*/cmake/export_*__rosidl_generator_pyExport.cmake)
shopt -u nullglob
[[ ${#exports[@]} -gt 0 ]] || die "no export_*__rosidl_generator_pyExport.cmake under $VENV/share"

fixed=0
for f in "${exports[@]}"; do
  if grep -q '/opt/python' "$f"; then
    # '|' is the sed delimiter; include paths do not contain it.
    sed -i -E \
      -e "s|/opt/python/[^;\"]*/include/python3\.[0-9]+|${PY_INC}|g" \
      -e "s|/opt/python/[^;\"]*/numpy/(_core/)?include|${NP_INC}|g" \
      "$f"
    fixed=$((fixed + 1))
  fi
done
if leftovers="$(grep -l '/opt/python' "${exports[@]}")"; then
  die "paths under /opt/python remain in: $leftovers"
fi
log "trap 1: ${#exports[@]} export files checked, $fixed rewritten (python include $PY_INC, numpy include $NP_INC)"

# ---------------------------------------------------------------------------------------------
# 2. colcon build of everything under ros2_ws/src.
# ---------------------------------------------------------------------------------------------
# Only the venv: a ROS installation sourced in the calling shell must not leak into this build.
export CMAKE_PREFIX_PATH="$VENV"
export AMENT_PREFIX_PATH="$VENV"
unset COLCON_PREFIX_PATH
export PATH="$VENV/bin:$PATH"

cd "$WS"
mkdir -p src
if [[ -z "$(find src -name package.xml -print -quit)" ]]; then
  die "no packages (package.xml) under $WS/src"
fi
log "packages: $("$VENV/bin/colcon" list --base-paths src --names-only | tr '\n' ' ')"

# colcon runs each CMake build's make with -j<cores> -l<cores> unless MAKEFLAGS has -j or -l. The
# load limit lets make start a second compile only while the 1-minute load average is below the
# core count: on 2 cores it stays there once one compile and colcon's other worker run, so the
# interface package compiled mostly one file at a time. An outer `make -jN` puts its jobserver in
# MAKEFLAGS, which is no better: colcon closes the jobserver's descriptors in its children, so
# their make falls back to -j1. Hence MAKEFLAGS=-j<APS_BUILD_JOBS, default the core count>, for
# the builds colcon starts only (the outer make's flags and variables mean nothing to them).
export MAKEFLAGS="-j${APS_BUILD_JOBS:-$(nproc)}"

t0=$SECONDS
# shellcheck disable=SC2086  # COLCON_EXTRA_ARGS is split on purpose
"$VENV/bin/colcon" build \
  --base-paths src \
  --build-base build \
  --install-base install \
  --event-handlers console_cohesion- status- summary+ \
  --cmake-args -DPython3_EXECUTABLE="$VPY" -DCMAKE_BUILD_TYPE=Release \
  ${COLCON_EXTRA_ARGS:-}
log "colcon build: $((SECONDS - t0)) s"

# ---------------------------------------------------------------------------------------------
# 3. Second install of the interface packages into the venv prefix (zero runtime variables).
# ---------------------------------------------------------------------------------------------
# `cmake --install <colcon's build dir> --prefix <venv>`: the files colcon's build made, a second
# time, with no second build (a second CMake build of aps_msgs cost as long as colcon's). What a
# build writes is the same for both prefixes (its CMake configs locate themselves); only the
# files that ament's templates fill with the configured prefix at configure time (local_setup.sh,
# package.sh) name colcon's install/<pkg>, and are rewritten to name the venv; the venv copy's
# parent_prefix_path is "{prefix}", as a build configured for the venv writes it. cmake --install
# overwrites the build dir's install_manifest.txt: colcon's is put back, the venv install's is
# kept in build/venv_prefix/<pkg>/. Files of the previous venv install that the new one no longer
# has (deleted or renamed messages) are removed afterwards, so the venv copy never keeps them.
if [[ "$APS_VENV_INSTALL" == 1 ]]; then
  t0=$SECONDS
  vbuild="$WS/build/venv_prefix"
  mkdir -p "$vbuild"
  venv_pkgs=()
  # name<TAB>path<TAB>(type), dependencies first
  # (fd 3, so that nothing run inside the loop can read the list from stdin)
  while IFS=$'\t' read -r -u 3 name path type; do
    [[ "$type" == "(ros.ament_cmake)" ]] || continue
    grep -q 'rosidl_generate_interfaces' "$path/CMakeLists.txt" || continue
    bdir="$WS/build/$name"
    vdir="$vbuild/$name"
    # A second CMake build of an earlier version of this script: only its manifest is needed.
    rm -f "$vdir.configure.log" "$vdir.build.log"
    [[ -f "$vdir/CMakeCache.txt" ]] && find "$vdir" -mindepth 1 -maxdepth 1 \
      -not -name install_manifest.txt -exec rm -rf {} +
    mkdir -p "$vdir"
    manifest="$vdir/install_manifest.txt"
    old_manifest="$vdir.previous_manifest.txt"
    if [[ -f "$manifest" ]]; then cp "$manifest" "$old_manifest"; else : >"$old_manifest"; fi
    colcon_manifest="$bdir/install_manifest.txt"
    cp "$colcon_manifest" "$vdir/colcon_manifest.txt"
    cmake --install "$bdir" --prefix "$VENV" >"$vdir.install.log" 2>&1 \
      || { cp "$vdir/colcon_manifest.txt" "$colcon_manifest"; cat "$vdir.install.log" >&2;
           die "cmake install of $name into $VENV failed"; }
    mv "$colcon_manifest" "$manifest"
    mv "$vdir/colcon_manifest.txt" "$colcon_manifest"
    # Text files naming colcon's prefix (grep -I: binaries never match), rewritten in place.
    colcon_prefix="$WS/install/$name"
    while IFS= read -r f; do
      case "$f" in "$VENV"/*) ;; *) continue ;; esac
      [[ -f "$f" && ! -L "$f" ]] && grep -qIF "$colcon_prefix" "$f" || continue
      sed -i "s|${colcon_prefix}|${VENV}|g" "$f"
    done <"$manifest"
    ppp="$VENV/share/ament_index/resource_index/parent_prefix_path/$name"
    [[ -f "$ppp" ]] && printf '{prefix}' >"$ppp"
    grep -qF "$colcon_prefix" "$VENV/share/$name/local_setup.sh" 2>/dev/null \
      && die "$VENV/share/$name/local_setup.sh still names $colcon_prefix"
    # cmake's install script byte-compiles the configured prefix's copy only: this one too.
    pydir="$(grep -m1 "/$name/__init__.py\$" "$manifest" || true)"
    [[ -z "$pydir" ]] || "$VPY" -m compileall -q "$(dirname "$pydir")" >/dev/null \
      || die "byte-compiling $name in $VENV failed"
    # Files the previous install had and this one has not (deleted or renamed messages).
    # Removed only after the new install, so the venv copy is never missing while we work.
    while IFS= read -r f; do
      case "$f" in "$VENV"/*) rm -f -- "$f"; log "removed stale $f" ;; esac
    done < <(LC_ALL=C comm -23 <(LC_ALL=C sort -u "$old_manifest") <(LC_ALL=C sort -u "$manifest"))
    venv_pkgs+=("$name")
    log "installed $name into the venv prefix $VENV ($((SECONDS - t0)) s; manifest: $manifest)"
  done 3< <("$VENV/bin/colcon" list --base-paths src --topological-order)
  # A plain venv Python without any ROS variables must import and serialize every message.
  if [[ ${#venv_pkgs[@]} -gt 0 ]]; then
    cd /  # nothing in the current directory may shadow the installed package
    env -u PYTHONPATH -u LD_LIBRARY_PATH -u AMENT_PREFIX_PATH -u COLCON_PREFIX_PATH \
      -u CMAKE_PREFIX_PATH -u _ROS_WHEELS_BOOTSTRAP_COMPLETE \
      "$VPY" - "${venv_pkgs[@]}" <<'PYEOF' || die "interface packages installed into the venv do not work"
import importlib
import sys

from rclpy.serialization import deserialize_message, serialize_message

for pkg in sys.argv[1:]:
    mod = importlib.import_module(f"{pkg}.msg")
    names = [n for n in dir(mod) if not n.startswith("_") and isinstance(getattr(mod, n), type)]
    for n in names:
        cls = getattr(mod, n)
        assert deserialize_message(serialize_message(cls()), cls) == cls(), n
    assert mod.__file__.startswith(sys.prefix), mod.__file__
    print(f"[build_ros] venv check: {pkg}.msg imports from {sys.prefix}, {len(names)} types serialize")
PYEOF
  fi
fi

log "install tree: $WS/install"
log "runtime environment: source tools/ros_env.sh"
