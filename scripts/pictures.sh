#!/usr/bin/env bash
# pictures.sh: regenerates the pictures of the README and docs/viewer.md from the
# current build: each shipped scenario (and the default run) in lockstep, recorded, and
# rendered in the real Rerun viewer at the end of the run.
#
#   RERUN_SHOT=/path/to/shot.sh scripts/pictures.sh
#
# RERUN_SHOT is a headless screenshot tool taking `IN.rrd OUT.png` (it runs the Rerun
# viewer of the recording's version with a software renderer, so no display is needed).
# The pictures land in docs/pictures/, 1600x900 PNGs.
set -euo pipefail
cd "$(dirname "$0")/.."
shot="${RERUN_SHOT:?set RERUN_SHOT to a screenshot tool that takes IN.rrd OUT.png}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/robot-mesh/target}"
cargo build --release -p sim-mesh
sim="$CARGO_TARGET_DIR/release/sim-mesh"
out=docs/pictures
mkdir -p "$out"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT

"$sim" run --rrd "$tmp/default.rrd" > /dev/null
"$shot" "$tmp/default.rrd" "$out/default-run.png"
for s in scenarios/*.toml; do
    name="$(basename "$s" .toml)"
    "$sim" run "$s" --rrd "$tmp/$name.rrd" > /dev/null
    "$shot" "$tmp/$name.rrd" "$out/$name.png"
done
ls -l "$out"
