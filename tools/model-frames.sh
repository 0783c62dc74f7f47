#!/usr/bin/env bash
# The README's gallery: one headless frame of every model in tests/data/models, as a new user
# gets it with no flag (`slfvk run MODEL --headless`: a 60 s budget, lit by the white
# environment where the model has no light), and one of the built-in scene. Each model bakes
# from a cold cache (a temporary XDG_CACHE_HOME), so the log beside each frame
# (docs/models/NAME.log) records the whole first run: plan notices, bake, compression, frame.
#
# Usage: tools/model-frames.sh [WIDTH HEIGHT]   (default 400×300); writes docs/models/.
set -euo pipefail
cd "$(dirname "$0")/.."
width=${1:-400}
height=${2:-300}
cargo build --release --quiet
out=docs/models
mkdir -p "$out"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
frame() { # NAME [SCENE]
  local name=$1
  shift
  local start=$SECONDS
  XDG_CACHE_HOME="$work/cache-$name" target/release/slfvk run "$@" --headless --frames 1 \
    --width "$width" --height "$height" --out "$work/$name" >"$work/$name.log" 2>&1
  echo "first run $((SECONDS - start)) s" >>"$work/$name.log"
  cp "$work/$name/frame-0000.png" "$out/$name.png"
  grep -v '^\s*$' "$work/$name.log" | sed "s|$work|\$CACHE|g; s|$PWD/||g" >"$out/$name.log"
  echo "$name: $((SECONDS - start)) s"
}
frame builtin
for dir in tests/data/models/*/; do
  model=$(ls "$dir"*.glb 2>/dev/null | head -1 || true)
  [ -n "$model" ] || model=$(ls "$dir"*.gltf | head -1)
  frame "$(basename "$dir")" "$model"
done
