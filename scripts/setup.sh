#!/usr/bin/env bash
# Set up the workspace from nothing, idempotently: .venv with pinned ROS 2 Jazzy wheels,
# the wheel include-path fix, and a colcon build of both packages. A second run with
# nothing changed installs and builds nothing.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
LOCK="$ROOT/requirements/lock.txt"
PIP_VERSION="26.3"

die() { echo "setup: error: $*" >&2; exit 1; }
say() { echo "setup: $*"; }

find_python() {
  for candidate in "${FLIPPER_PYTHON:-}" python3.11 python3; do
    [ -n "$candidate" ] || continue
    command -v "$candidate" >/dev/null 2>&1 || continue
    if "$candidate" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' 2>/dev/null; then
      echo "$candidate"; return 0
    fi
  done
  return 1
}

check_tools() {
  local missing=()
  for tool in gcc g++ cmake make; do
    command -v "$tool" >/dev/null 2>&1 || missing+=("$tool")
  done
  [ ${#missing[@]} -eq 0 ] || die "missing build tools: ${missing[*]} (Debian: apt-get install build-essential cmake)"
}

hash_of() { cat "$@" | sha256sum | cut -d' ' -f1; }

install_wheels() {
  local stamp="$VENV/.flipper-lock.sha256" want
  want="$(hash_of "$LOCK")"
  if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
    say "python packages up to date ($VENV)"
    return 0
  fi
  say "installing pinned packages into $VENV (about a minute from a cold cache)"
  local log="$ROOT/log/pip-install.txt"
  { "$VENV/bin/python" -m pip install -q --disable-pip-version-check "pip==$PIP_VERSION" &&
    "$VENV/bin/python" -m pip install -q --disable-pip-version-check -r "$LOCK"; } >"$log" 2>&1 \
    || { grep -E '^ERROR' "$log" | tail -5 >&2
         die "pip could not install requirements/lock.txt (is the package index reachable? see $log)"; }
  fix_wheel_include_paths
  echo "$want" > "$stamp"
}

# The ROS wheels' CMake exports name the wheel build machine's Python paths
# (see shared/platform.md); point them at this interpreter. Idempotent.
fix_wheel_include_paths() {
  local include numpy_include
  include="$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_path("include"))')"
  numpy_include="$("$VENV/bin/python" -c 'import numpy; print(numpy.get_include())')"
  local files
  files="$(grep -rl --include='*.cmake' -e '/opt/python/cp311-cp311' "$VENV/share" || true)"
  [ -z "$files" ] || echo "$files" | xargs sed -i \
    -e "s#/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include#$numpy_include#g" \
    -e "s#/opt/python/cp311-cp311/include/python3.11#$include#g"
}

build_inputs() {
  # Everything whose change needs a colcon build (Python code is symlinked, not copied).
  cd "$ROOT"
  {
    ls package.xml setup.py setup.cfg LICENSE CHANGELOG.rst flipper_interfaces_msgs/package.xml \
       flipper_interfaces_msgs/CMakeLists.txt
    find resource config launch urdf foxglove flipper_interfaces_msgs/msg flipper_interfaces_msgs/srv \
       flipper_interfaces_msgs/action local_interfaces -type f -not -path '*/__pycache__/*' 2>/dev/null
  } | sort
}

# tf2_msgs for /tf: the real package where Python finds one (a sourced full install);
# else the standard message, built from local_interfaces/ into this checkout's build only
# (copied under build/, which colcon ignores, so a user's workspace never finds it).
local_tf2_msgs() {
  # (found in this checkout's own install/ from an earlier build does not count)
  ROOT="$ROOT" "$VENV/bin/python" -c 'import os, sys, tf2_msgs
sys.exit(tf2_msgs.__file__.startswith(os.path.join(os.environ["ROOT"], "install", "")))' \
    2>/dev/null && return 0
  local copy="$ROOT/build/local_interfaces/tf2_msgs"
  rm -rf "$copy" && mkdir -p "$copy" && cp -r "$ROOT/local_interfaces/tf2_msgs/." "$copy/"
  mv "$copy/package.xml.in" "$copy/package.xml"
  echo "$copy"
}

colcon_build() {
  local stamp="$ROOT/install/.flipper-build.sha256" want extra
  extra="$(local_tf2_msgs)"
  want="$( (build_inputs; build_inputs | xargs cat; cat "$VENV/.flipper-lock.sha256"; echo "$extra") | sha256sum | cut -d' ' -f1)"
  if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
    say "colcon build up to date ($ROOT/install)"
    return 0
  fi
  say "colcon build (flipper_interfaces_msgs, flipper_control${extra:+, tf2_msgs from local_interfaces})"
  (
    cd "$ROOT"
    export CMAKE_PREFIX_PATH="$VENV" AMENT_PREFIX_PATH="$VENV"
    # shellcheck disable=SC1091
    source "$VENV/bin/activate"
    colcon --log-base "$ROOT/log" build --symlink-install --base-paths . flipper_interfaces_msgs $extra \
      --build-base "$ROOT/build" --install-base "$ROOT/install" \
      --event-handlers console_cohesion- status- summary+ \
      --cmake-args -DBUILD_TESTING=OFF -DPython3_EXECUTABLE="$VENV/bin/python" >"$ROOT/log/colcon-build.txt" 2>&1 \
      || { tail -40 "$ROOT/log/colcon-build.txt" >&2; die "colcon build failed; full log in log/colcon-build.txt"; }
  )
  echo "$want" > "$stamp"
}

# The tests' independent Foxglove client (test/foxglove_client): Foxglove's own protocol
# client and CDR codec from npm, pinned by its package-lock.json.
install_test_client() {
  local dir="$ROOT/test/foxglove_client" stamp="$ROOT/test/foxglove_client/node_modules/.flipper-lock.sha256" want
  if ! command -v npm >/dev/null 2>&1; then
    say "npm not found: the Foxglove protocol test will skip (Debian: apt-get install nodejs npm)"
    return 0
  fi
  want="$(hash_of "$dir/package-lock.json")"
  if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
    say "test client up to date ($dir)"
    return 0
  fi
  say "installing the test client's npm packages ($dir)"
  (cd "$dir" && npm ci --no-audit --no-fund --loglevel=error >"$ROOT/log/npm-ci.txt" 2>&1) \
    || { tail -5 "$ROOT/log/npm-ci.txt" >&2; die "npm ci failed in $dir (see log/npm-ci.txt)"; }
  echo "$want" > "$stamp"
}

main() {
  local python
  python="$(find_python)" || die "Python 3.11 is required (set FLIPPER_PYTHON=/path/to/python3.11)"
  check_tools
  if [ ! -x "$VENV/bin/python" ]; then
    say "creating $VENV with $python"
    "$python" -m venv "$VENV" || die "cannot create $VENV (Debian: apt-get install python3.11-venv)"
  fi
  mkdir -p "$ROOT/log"
  install_wheels
  colcon_build
  install_test_client
}

main "$@"
