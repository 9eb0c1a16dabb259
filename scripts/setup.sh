#!/usr/bin/env bash
# Set up ik_service in .venv at the repository root, idempotently:
#   1. create .venv with Python 3.11 if it is missing;
#   2. pip install requirements.txt (skipped while requirements.txt is unchanged);
#   3. build interfaces/ik_service_interfaces with plain cmake against the venv
#      and install it into the venv (skipped while its sources are unchanged);
#   4. pip install -e ., which compiles src/compiled_search*.cpp and src/analytic_compiled.cpp
#      (skipped while setup.py, setup.cfg, package.xml and the src/ files are unchanged).
# Works as any user: nothing is written outside the repository.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
STAMPS="$VENV/.ik_service_setup"
INTERFACES="$ROOT/interfaces/ik_service_interfaces"
BUILD_DIR="$VENV/build/ik_service_interfaces"
PIP_LOG="$STAMPS/pip.log"

log() { printf '[setup] %s\n' "$*"; }
die() { printf '[setup] error: %s\n' "$*" >&2; exit 1; }

# Digest of the given files' names and contents, plus a salt.
digest() {
  local salt="$1"; shift
  { printf '%s\n' "$salt"; for f in "$@"; do printf '%s\n' "${f#"$ROOT"/}"; cat "$f"; done; } \
    | sha256sum | cut -d' ' -f1
}
stamp_is() { [[ -f "$STAMPS/$1" && "$(cat "$STAMPS/$1")" == "$2" ]]; }
write_stamp() { mkdir -p "$STAMPS"; printf '%s\n' "$2" > "$STAMPS/$1"; }

find_python() {
  local candidate
  for candidate in "${PYTHON:-}" python3.11 python3; do
    [[ -n "$candidate" ]] || continue
    if command -v "$candidate" >/dev/null 2>&1 &&
        "$candidate" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))'; then
      command -v "$candidate"
      return 0
    fi
  done
  return 1
}

# 1. The virtualenv.
if [[ ! -x "$VENV/bin/python" ]]; then
  python="$(find_python)" || die "Python 3.11 not found (the ROS 2 Jazzy wheels need CPython 3.11); set PYTHON=/path/to/python3.11"
  log "creating $VENV with $python"
  "$python" -m venv "$VENV"
fi
PY="$VENV/bin/python"

# 2. The pinned requirements.
req_digest="$(digest "$("$PY" -c 'import sys; print(sys.version)')" "$ROOT/requirements.txt")"
if stamp_is requirements "$req_digest"; then
  log "requirements unchanged"
else
  log "installing requirements.txt (about a minute on a fresh venv; log: $PIP_LOG)"
  mkdir -p "$STAMPS"
  pip_pin="$(grep -E '^pip==' "$ROOT/requirements.txt" || true)"
  { if [[ -n "$pip_pin" ]]; then
      "$PY" -m pip install --disable-pip-version-check --progress-bar off "$pip_pin"
    fi &&
    "$PY" -m pip install --disable-pip-version-check --progress-bar off \
      -r "$ROOT/requirements.txt"; } > "$PIP_LOG" 2>&1 ||
    { tail -n 40 "$PIP_LOG" >&2; die "pip install -r requirements.txt failed (see $PIP_LOG)"; }
  write_stamp requirements "$req_digest"
fi

# 3. The interface package, built with cmake against the venv.
command -v cmake >/dev/null 2>&1 || die "cmake not found"
mapfile -t interface_files < <(find "$INTERFACES" -type f | LC_ALL=C sort)
if_digest="$(digest "$req_digest $(cmake --version | head -n1)" "${interface_files[@]}")"
interface_ok() {
  "$PY" -c 'from ik_service_interfaces.srv import SolveIK; SolveIK.Request(); SolveIK.Response()' \
    >/dev/null 2>&1
}
if stamp_is interfaces "$if_digest" && interface_ok; then
  log "ik_service_interfaces unchanged"
else
  log "building ik_service_interfaces into $VENV"
  rm -rf "$BUILD_DIR"
  mkdir -p "$(dirname "$BUILD_DIR")"
  # The ament index and CMake packages of the wheels live in the venv.
  export AMENT_PREFIX_PATH="$VENV" CMAKE_PREFIX_PATH="$VENV" PATH="$VENV/bin:$PATH"
  cmake -S "$INTERFACES" -B "$BUILD_DIR" \
    -DCMAKE_BUILD_TYPE=Release \
    -DCMAKE_INSTALL_PREFIX="$VENV" \
    -DCMAKE_PREFIX_PATH="$VENV" \
    -DPython3_EXECUTABLE="$PY" \
    -DPython3_FIND_VIRTUALENV=ONLY \
    -DBUILD_TESTING=OFF \
    > "$BUILD_DIR.configure.log" 2>&1 ||
    { cat "$BUILD_DIR.configure.log" >&2; die "cmake configure failed"; }
  cmake --build "$BUILD_DIR" --parallel "$(nproc)" > "$BUILD_DIR.build.log" 2>&1 ||
    { cat "$BUILD_DIR.build.log" >&2; die "cmake build failed"; }
  cmake --install "$BUILD_DIR" > "$BUILD_DIR.install.log" 2>&1 ||
    { cat "$BUILD_DIR.install.log" >&2; die "cmake install failed"; }
  interface_ok || die "ik_service_interfaces installed but 'from ik_service_interfaces.srv import SolveIK' fails"
  write_stamp interfaces "$if_digest"
fi

# 4. ik_service itself, in develop mode.
pkg_digest="$(digest "$req_digest" "$ROOT/setup.py" "$ROOT/setup.cfg" "$ROOT/package.xml" \
  "$ROOT/src/compiled_search.hpp" "$ROOT/src/compiled_search.cpp" \
  "$ROOT/src/compiled_search_bindings.cpp" "$ROOT/src/analytic_compiled.cpp")"
compiled_ok() {
  "$PY" -c 'from ik_service.solvers import _compiled; from ik_service.analytic import _compiled' \
    >/dev/null 2>&1
}
if stamp_is package "$pkg_digest" && [[ -x "$VENV/bin/ik_node" ]] && compiled_ok; then
  log "ik_service (editable) unchanged"
else
  log "installing ik_service in develop mode (compiles src/*.cpp, about a minute)"
  "$PY" -m pip install --disable-pip-version-check --no-build-isolation --no-deps \
    -e "$ROOT" > "$PIP_LOG" 2>&1 ||
    { tail -n 40 "$PIP_LOG" >&2; die "pip install -e . failed (see $PIP_LOG)"; }
  [[ -x "$VENV/bin/ik_node" ]] || die "pip install -e . did not install $VENV/bin/ik_node"
  compiled_ok || die "pip install -e . did not build ik_service.solvers._compiled and ik_service.analytic._compiled"
  write_stamp package "$pkg_digest"
fi
log "ready: $VENV"
