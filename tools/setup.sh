#!/usr/bin/env bash
# Prepares a fresh Debian 12 machine (as root) to build, run and test slfvk.
# Idempotent: installs only what is missing, rebuilds the shaderc archive only when absent.
#
# 1. System packages: lavapipe (mesa-vulkan-drivers), the Vulkan loader, the Khronos
#    validation layer, shaderc's static libraries, Xvfb for window tests, a font (DejaVu)
#    for the text of the benchmark plots.
# 2. A combined static shaderc archive in .shaderc/ (see .cargo/config.toml): Debian's
#    libshaderc leaves glslang/SPIRV-Tools symbols undefined, so shaderc-sys cannot link it as
#    shipped; merging Debian's static archives into one is quick and avoids building shaderc
#    from source (~11 minutes with cmake). README.md, "Set-up", says more.
set -euo pipefail
cd "$(dirname "$0")/.."

packages=(mesa-vulkan-drivers libvulkan1 vulkan-validationlayers libshaderc-dev xvfb fonts-dejavu-core)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed' || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing ${missing[*]}"
  if [ "$(id -u)" -ne 0 ]; then
    echo "setup: need root to install system packages: ${missing[*]}" >&2
    exit 1
  fi
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

if ! command -v cargo >/dev/null 2>&1; then
  echo "setup: cargo not found; install a Rust toolchain (rustup) first" >&2
  exit 1
fi

lib=/usr/lib/x86_64-linux-gnu
archive=.shaderc/libshaderc_combined.a
if [ ! -s "$archive" ]; then
  echo "setup: merging Debian's shaderc/glslang/SPIRV-Tools archives into $archive"
  mkdir -p .shaderc
  script="create $archive.tmp"$'\n'
  for a in libshaderc_combined.a libglslang.a libMachineIndependent.a libGenericCodeGen.a \
           libOSDependent.a libOGLCompiler.a libHLSL.a libSPIRV.a libSPIRV-Tools-opt.a \
           libSPIRV-Tools.a; do
    if [ ! -f "$lib/$a" ]; then
      echo "setup: $lib/$a is missing (is libshaderc-dev installed?)" >&2
      exit 1
    fi
    script+="addlib $lib/$a"$'\n'
  done
  script+=$'save\nend\n'
  ar -M <<<"$script"
  mv "$archive.tmp" "$archive"
  # shaderc-sys does not notice a new archive by itself.
  cargo clean -q -p shaderc-sys 2>/dev/null || true
fi
echo "setup: ready"
