#!/usr/bin/env bash
# The whole test suite, as README.md gives it and .ci/run calls it:
# set-up (system packages, shaderc archive), formatting, lints, docs, every test with the GPU
# tests required on lavapipe under the validation layer, then the GPU tests again under the
# layer's synchronization validation.
#
# The second pass covers every test target that opens a device, found by its use of the GPU
# harness (`common::gpu(`, which every GPU test calls to open or skip), so a new GPU test is
# in it without editing this list. CLI tests that spawn `slfvk` pass SLFVK_VALIDATION on to
# the child through the environment. The library's unit tests run too: among them the canary
# (engine/gpu/validation_canary.rs) that records a hazard on purpose and fails unless the layer
# reports it, so "zero messages" cannot mean "synchronization validation was off".
#
# Nothing is skipped quietly: SLFVK_REQUIRE_GPU=1 fails a GPU test that finds no Vulkan device,
# and SLFVK_STRICT=1 fails every other skip where the machine has what the test needs (Xvfb,
# which set-up installs; a tmpfs mount where the process has CAP_SYS_ADMIN, as root on CI).
# The suite reads only files inside the repository (tests/data), so a plain clone runs it.
set -euo pipefail
cd "$(dirname "$0")/.."
tools/setup.sh
for component in fmt clippy; do
  if ! cargo "$component" --version >/dev/null 2>&1; then
    echo "test: cargo $component is missing (rustup component add ${component/fmt/rustfmt})" >&2
    exit 1
  fi
done
set -x
cargo fmt --check
cargo clippy --all-targets -- -D warnings
RUSTDOCFLAGS="-D warnings" cargo doc --no-deps --quiet
export SLFVK_REQUIRE_GPU=1 SLFVK_STRICT=1
cargo test
gpu_tests=()
for file in $(grep -l 'common::gpu(' tests/*.rs); do
  gpu_tests+=(--test "$(basename "$file" .rs)")
done
SLFVK_VALIDATION=sync cargo test --lib "${gpu_tests[@]}"
