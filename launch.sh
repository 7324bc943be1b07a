#!/usr/bin/env bash
# Starts the copycell cell: builds the release binaries if they are out of date, then runs
# the supervisor (`copycell up`), which starts every process of the cell and stops them in
# order on Ctrl-C.
#
#   ./launch.sh [--robot mock|ur|ur-sim] [--robot-host HOST] [--scene DIR|FILE] [--once] [--config FILE]
#
#   --robot       mock (default): mock-robot stands in for the arm, no network.
#                 ur: ur-bridge drives a real UR5 at --robot-host over RTDE.
#                 ur-sim: ur-bridge drives mock-ur, a stand-in controller on loopback.
#   --robot-host  the UR controller's address (default: cell.toml's robot.host).
#   --scene       what to build: a folder with target.csv, target-camera.json, layout.csv and
#                 layout-camera.json (or a scene.json), or an assembly-scene/1 file.
#                 Default: the embedded demo, config/demo.
#   --once        exit when the scene is built: 0 built, 1 failed or plan not solved,
#                 2 bad input or configuration. Without it the cell stays up and builds
#                 every new scene dropped into var/<prefix>/inbox/.
#   --config      the cell configuration (default: config/cell.toml).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
# Paths the caller gives are relative to the caller's folder, not the repository's.
absolute() { case "$1" in /*) printf '%s' "$1" ;; *) printf '%s/%s' "$PWD" "$1" ;; esac; }

config="$here/config/cell.toml"
scene="$here/config/demo"
args=()
while [[ $# -gt 0 ]]; do
  case "$1" in
    --robot|--robot-host)
      [[ $# -ge 2 ]] || { echo "launch.sh: $1 needs a value" >&2; exit 2; }
      args+=("$1" "$2"); shift 2 ;;
    --scene)
      [[ $# -ge 2 ]] || { echo "launch.sh: --scene needs a folder or file" >&2; exit 2; }
      scene="$(absolute "$2")"; shift 2 ;;
    --config)
      [[ $# -ge 2 ]] || { echo "launch.sh: --config needs a file" >&2; exit 2; }
      config="$(absolute "$2")"; shift 2 ;;
    --once) args+=("--once"); shift ;;
    -h|--help) sed -n '2,20p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "launch.sh: unknown option $1 (see ./launch.sh --help)" >&2; exit 2 ;;
  esac
done

cd "$here"
if ! command -v cargo >/dev/null; then
  echo "launch.sh: cargo is not installed (https://rustup.rs)" >&2
  exit 1
fi
echo "[launch] building the release binaries (a no-op when up to date)…"
# With the features the README's test command builds, so that running one after the other
# reuses every artefact instead of rebuilding the planner and all that depends on it (the
# `physics` feature only adds the rapier check of `planner bench` and the tests).
cargo build --release --workspace --quiet --features copycell-planner/physics

# Cargo puts the binaries under CARGO_TARGET_DIR when it is set (relative to this folder).
exec "${CARGO_TARGET_DIR:-target}/release/copycell" up --config "$config" --scene "$scene" "${args[@]}"
