#!/usr/bin/env bash
# The whole test suite, as README.md gives it and .ci/run calls it:
# set-up (system packages, shaderc archive), formatting, lints, docs, every test with the GPU
# tests required on lavapipe under the validation layer, then the GPU tests again under the
# layer's synchronization validation.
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
SLFVK_REQUIRE_GPU=1 cargo test
SLFVK_REQUIRE_GPU=1 SLFVK_VALIDATION=sync cargo test --test gpu_core
