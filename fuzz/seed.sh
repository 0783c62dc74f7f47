#!/usr/bin/env bash
# Fills fuzz/corpus/<target>/ with seeds: the small glTF/GLB files of tests/data (the models
# and the validator corpus, provenance in tests/data/README.md), a tiny bake of the built-in
# scene with its compression, one shard of that bake, and an adaptive bake (format version 2).
set -euo pipefail
cd "$(dirname "$0")"
mkdir -p corpus/gltf_import corpus/slfraw corpus/slf
find ../tests/data \( -name '*.gltf' -o -name '*.glb' \) -size -64k -print0 |
  while IFS= read -r -d '' file; do
    cp "$file" "corpus/gltf_import/$(sha1sum <"$file" | cut -c1-16)"
  done
cargo run --quiet --manifest-path ../Cargo.toml -- bake -o corpus/slfraw/tiny.slfraw --fresh \
  --quality draft --x 2 --y 2 --z 2 --w 2 --s 1 --spp 1 >/dev/null
cargo run --quiet --manifest-path ../Cargo.toml -- bake -o corpus/slfraw/shard.slfraw --fresh \
  --quality draft --x 2 --y 2 --z 2 --w 2 --s 1 --spp 1 --shard 1/3 >/dev/null
cargo run --quiet --manifest-path ../Cargo.toml -- bake -o corpus/slfraw/adaptive.slfraw --fresh \
  --quality draft --x 2 --y 2 --z 2 --w 2 --s 1 --spp 1 --target-error 20 >/dev/null
cargo run --quiet --manifest-path ../Cargo.toml -- compress corpus/slfraw/tiny.slfraw \
  -o corpus/slf/tiny.slf --backend cpu >/dev/null
echo "seeds: $(ls corpus/gltf_import | wc -l) glTF, $(ls corpus/slfraw | wc -l) slfraw, $(ls corpus/slf | wc -l) slf"
