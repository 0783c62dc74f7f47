#!/usr/bin/env bash
# One script for a machine with a real Vulkan GPU: build in release, list the devices, run the
# self-check and the GPU test targets on the chosen device, measure `bench fps` at 1920×1080 for
# k = 1, 2, 4, 8 with f16 and f32 maps, and `bench cpca`, then write one JSON and one markdown
# file of the figures.
#
#   tools/gpu-bench.sh [--small] [--no-build] [--out DIR]
#
#   --small      scale every size down (160×90 frames, 32² maps, a small CPCA matrix, a few
#                frames): the smoke test runs this on lavapipe (tests/gpu_bench_script.rs)
#   --no-build   use the binary already built (also implied by SLFVK_BIN=path/to/slfvk)
#   --out DIR    where gpu-bench.json, gpu-bench.md and the logs go (default gpu-bench-out)
#
# Environment: SLFVK_BIN (the slfvk binary), SLFVK_DEVICE (a device-name substring; default the
# device slfvk chooses, a discrete GPU first), GPU_TESTS (space-separated test targets; set it
# empty to run none; default below), CARGO_PROFILE (release).
#
# The maps are synthetic (`bench fps --synthetic paper`): every shape of the built-in scene gets
# the seed's Table 3.1 sizes (X×Y 256², Z×W 64×32, k 8, η 256) filled with noise — the bytes
# and fetch pattern of a paper bake without the hours of baking one. `bench cpca` runs its
# default size (the seed's sphere, 65536 × 2048), with `--backend gpu` when this slfvk has it.
#
# Time on an H100-class machine: see BENCHMARKS.md, "Real-time on a GPU: tools/gpu-bench.sh".
set -euo pipefail

small=0
build=1
out=gpu-bench-out
while [ $# -gt 0 ]; do
    case "$1" in
        --small) small=1 ;;
        --no-build) build=0 ;;
        --out) out="$2"; shift ;;
        -h|--help) sed -n '2,24p' "$0"; exit 0 ;;
        *) echo "gpu-bench.sh: unknown argument $1 (see --help)" >&2; exit 2 ;;
    esac
    shift
done

root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"
profile="${CARGO_PROFILE:-release}"
if [ -n "${SLFVK_BIN:-}" ]; then
    build=0
    bin="$SLFVK_BIN"
else
    bin="$root/target/$profile/slfvk"
fi
mkdir -p "$out"
out="$(cd "$out" && pwd)"
log="$out/gpu-bench.log"
: > "$log"

if [ "$small" = 1 ]; then
    fps_size=(--width 160 --height 90 --frames 6 --warmup 1 --copy-mib 16 --synthetic small)
    cpca_size=(--rows 1024 --columns 128 --terms 4 --clusters 8)
else
    fps_size=(--width 1920 --height 1080 --frames 200 --warmup 20 --synthetic paper)
    cpca_size=()
fi
default_tests="gpu_core raster_parity raster_render raster_builtin raster_environment embed cpca_gpu cpca_parity faults viewer"
gpu_tests="${GPU_TESTS-$default_tests}"

# step NAME COMMAND...: runs it, its output to $out/NAME.txt and the log, its seconds and exit
# status noted for the summary; the script goes on after a failure and fails at the end.
steps=()
failed=0
step() {
    local name="$1"; shift
    local start end rc
    start=$(date +%s.%N)
    echo "== $name: $*" | tee -a "$log"
    set +e
    "$@" > "$out/$name.txt" 2>&1
    rc=$?
    set -e
    end=$(date +%s.%N)
    cat "$out/$name.txt" >> "$log"
    local seconds
    seconds=$(awk -v a="$start" -v b="$end" 'BEGIN { printf "%.1f", b - a }')
    echo "== $name: exit $rc in $seconds s" | tee -a "$log"
    steps+=("$name $rc $seconds")
    [ "$rc" = 0 ] || failed=1
}

started=$(date +%s.%N)
if [ "$build" = 1 ]; then
    step build cargo build --profile "$profile" --bin slfvk
fi
[ -x "$bin" ] || { echo "gpu-bench.sh: no slfvk binary at $bin" >&2; exit 1; }

step devices "$bin" devices
if [ -z "${SLFVK_DEVICE:-}" ]; then
    # "slfvk uses: NAME (override with …)": the device slfvk chooses.
    SLFVK_DEVICE="$(sed -n 's/^slfvk uses: \(.*\) (override with.*/\1/p' "$out/devices.txt" | head -n 1)"
fi
export SLFVK_DEVICE
echo "SLFVK_DEVICE=$SLFVK_DEVICE" | tee -a "$log"
step selfcheck "$bin" selfcheck

for target in $gpu_tests; do
    step "test-$target" cargo test --profile "$profile" --test "$target"
done

for precision in f16 f32; do
    step "fps-$precision" "$bin" bench fps "${fps_size[@]}" --precision "$precision" \
        --terms 1,2,4,8 --json "$out/fps-$precision.json"
done

cpca_backend=()
if "$bin" bench cpca --help 2>/dev/null | grep -q -- '--backend'; then
    cpca_backend=(--backend gpu)
else
    echo "bench cpca has no --backend here: the CPU stages are measured" | tee -a "$log"
fi
step cpca "$bin" bench cpca "${cpca_size[@]}" "${cpca_backend[@]}"
total=$(awk -v a="$started" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }')

# ---- one JSON and one markdown file ----

# A JSON string of stdin (backslash, quote, tab, carriage return escaped; lines joined by \n).
json_string() {
    sed -e 's/\\/\\\\/g' -e 's/"/\\"/g' -e 's/\t/\\t/g' -e 's/\r/\\r/g' \
        | awk 'BEGIN { printf "\"" } { if (NR > 1) printf "\\n"; printf "%s", $0 } END { printf "\"" }'
}
json_file_or_null() {
    if [ -s "$1" ]; then cat "$1"; else printf 'null'; fi
}

{
    printf '{\n  "small": %s,\n  "device": ' "$([ "$small" = 1 ] && echo true || echo false)"
    printf '%s' "$SLFVK_DEVICE" | json_string
    printf ',\n  "seconds": %s,\n  "steps": [' "$total"
    sep=""
    for s in "${steps[@]}"; do
        read -r name rc seconds <<< "$s"
        printf '%s\n    {"name": "%s", "exit": %s, "seconds": %s, "output": ' "$sep" "$name" "$rc" "$seconds"
        json_string < "$out/$name.txt"
        printf '}'
        sep=","
    done
    printf '\n  ],\n  "fps_f16": '
    json_file_or_null "$out/fps-f16.json"
    printf ',\n  "fps_f32": '
    json_file_or_null "$out/fps-f32.json"
    printf '\n}\n'
} > "$out/gpu-bench.json.tmp"
mv "$out/gpu-bench.json.tmp" "$out/gpu-bench.json"

{
    echo "# slfvk on $SLFVK_DEVICE"
    echo
    echo "tools/gpu-bench.sh$([ "$small" = 1 ] && echo " --small"), $(date -u '+%Y-%m-%d %H:%M UTC'), $total s in all."
    echo
    echo "| step | exit | seconds |"
    echo "|---|---|---|"
    for s in "${steps[@]}"; do
        read -r name rc seconds <<< "$s"
        echo "| $name | $rc | $seconds |"
    done
    for name in devices selfcheck fps-f16 fps-f32 cpca; do
        [ -f "$out/$name.txt" ] || continue
        echo
        echo "## $name"
        echo
        echo '```'
        cat "$out/$name.txt"
        echo '```'
    done
} > "$out/gpu-bench.md.tmp"
mv "$out/gpu-bench.md.tmp" "$out/gpu-bench.md"

echo "gpu-bench: $total s; figures in $out/gpu-bench.json and $out/gpu-bench.md"
exit "$failed"
