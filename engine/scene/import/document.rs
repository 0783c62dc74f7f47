//! The document: JSON or GLB parsed and validated (minus the `gltf` crate's checks that panic
//! or refuse what this importer tolerates), the extensions checked, and every buffer loaded
//! from the GLB chunk, a data URI or a regular file.

use std::path::Path;

use anyhow::{anyhow, bail, ensure, Context, Result};
use gltf::Document;

/// The log target of every import warning: the importer's module, so `RUST_LOG` filters and
/// the messages' prefix do not depend on which of its files warns.
pub(super) const LOG_TARGET: &str = "slfvk::scene::import";

/// glTF extensions this importer reads (and the exporter may write).
pub const SUPPORTED_EXTENSIONS: &[&str] = &[
    "KHR_draco_mesh_compression",
    "KHR_lights_punctual",
    "KHR_materials_emissive_strength",
    "KHR_materials_ior",
    "KHR_materials_specular",
    "KHR_materials_transmission",
    "KHR_mesh_quantization",
    "KHR_texture_transform",
];

/// Parses JSON or GLB, checks the extensions, then validates the document.
pub(super) fn parse_document(bytes: &[u8]) -> Result<(Document, Option<Vec<u8>>)> {
    if bytes.starts_with(b"glTF") {
        check_glb_header(bytes)?;
    }
    let gltf::Gltf { document, blob } =
        gltf::Gltf::from_slice_without_validation(bytes).context("parsing glTF")?;
    let mut json = document.into_json();
    check_extensions(&json.extensions_required, &json.extensions_used)?;
    // Checked above against our own list; the gltf crate's list is narrower.
    json.extensions_required.clear();
    check_position_references(&json)?;
    Ok((validate(json)?, blob))
}

/// The GLB header checks the `gltf` crate's reader relies on without making (it underflows on a
/// declared length below the header size).
fn check_glb_header(bytes: &[u8]) -> Result<()> {
    let word = |at: usize| {
        bytes
            .get(at..at + 4)
            .map(|w| u32::from_le_bytes([w[0], w[1], w[2], w[3]]))
    };
    let (version, length) = (word(4), word(8));
    ensure!(version == Some(2), "GLB version is {version:?}, expected 2");
    let length = length.ok_or_else(|| anyhow!("GLB header is truncated"))? as usize;
    ensure!(
        (20..=bytes.len()).contains(&length),
        "GLB declares {length} bytes but the file has {}",
        bytes.len()
    );
    Ok(())
}

/// Every primitive's POSITION accessor exists (the `gltf` crate's validation indexes it
/// before checking the index).
fn check_position_references(json: &gltf::json::Root) -> Result<()> {
    for (m, mesh) in json.meshes.iter().enumerate() {
        for (p, primitive) in mesh.primitives.iter().enumerate() {
            for (semantic, accessor) in &primitive.attributes {
                ensure!(
                    accessor.value() < json.accessors.len(),
                    "mesh {m} primitive {p}: attribute {semantic:?} refers to accessor {}, \
                     but there are {} accessors",
                    accessor.value(),
                    json.accessors.len()
                );
            }
        }
    }
    Ok(())
}

/// The `gltf` crate's validation (every index in range, which its API relies on), minus the
/// rules this importer does not need: an accessor without a buffer view is all zeros (spec
/// §3.6.2.2, handled by the reader), and POSITION `min`/`max` are never read.
fn validate(json: gltf::json::Root) -> Result<Document> {
    use gltf::json::validation::Validate;
    let mut errors = Vec::new();
    json.validate(&json, gltf::json::Path::new, &mut |path, error| {
        let path = path();
        if !is_tolerated(path.as_str(), &error) {
            errors.push(format!("{path}: {error}"));
        }
    });
    ensure!(errors.is_empty(), "invalid glTF: {}", errors.join("; "));
    Ok(Document::from_json_without_validation(json))
}

fn is_tolerated(path: &str, error: &gltf::json::validation::Error) -> bool {
    let missing = matches!(error, gltf::json::validation::Error::Missing);
    let accessor_view = path.starts_with("accessors[") && path.ends_with("].bufferView");
    let position_bounds = path.ends_with(".attributes[\"POSITION\"].min")
        || path.ends_with(".attributes[\"POSITION\"].max");
    missing && (accessor_view || position_bounds)
}

/// Errors on a required extension we cannot honour; warns on an unknown used one.
fn check_extensions(required: &[String], used: &[String]) -> Result<()> {
    if let Some(missing) = required
        .iter()
        .find(|name| !SUPPORTED_EXTENSIONS.contains(&name.as_str()))
    {
        bail!(
            "the file requires glTF extension {missing}, which slfvk does not support \
             (supported: {})",
            SUPPORTED_EXTENSIONS.join(", ")
        );
    }
    for name in used {
        if !SUPPORTED_EXTENSIONS.contains(&name.as_str()) {
            log::warn!(
                target: LOG_TARGET,
                "glTF extension {name} is used but not supported; ignoring it"
            );
        }
    }
    Ok(())
}

/// A buffer's bytes, or why they could not be loaded (reported only when an accessor or image
/// actually reads the buffer, so an unused broken buffer does not fail a load).
pub(super) type BufferData = std::result::Result<Vec<u8>, String>;

/// Loads every buffer: the GLB binary chunk, data URIs, or files relative to `base`.
pub(super) fn load_buffers(
    document: &Document,
    base: &Path,
    blob: Option<Vec<u8>>,
) -> Vec<BufferData> {
    let mut blob = blob;
    document
        .buffers()
        .map(|buffer| {
            let data = match buffer.source() {
                gltf::buffer::Source::Bin => blob
                    .take()
                    .ok_or_else(|| anyhow!("it has no URI and there is no GLB binary chunk")),
                gltf::buffer::Source::Uri(uri) => read_uri(base, uri),
            };
            let data = data.map_err(|e| format!("{e:#}"))?;
            if data.len() < buffer.length() {
                return Err(format!(
                    "it declares {} bytes but holds {}",
                    buffer.length(),
                    data.len()
                ));
            }
            Ok(data)
        })
        .collect()
}

/// The bytes behind a URI: a base64 `data:` URI or a (percent-encoded) path relative to `base`.
pub(super) fn read_uri(base: &Path, uri: &str) -> Result<Vec<u8>> {
    if let Some(data) = uri.strip_prefix("data:") {
        let (_, payload) = data
            .split_once(";base64,")
            .ok_or_else(|| anyhow!("data URI is not base64 ({})", shorten(uri)))?;
        return base64::decode(payload)
            .with_context(|| format!("decoding base64 data URI {}", shorten(uri)));
    }
    ensure!(
        !uri.contains("://"),
        "URI {uri} uses an unsupported scheme (only relative paths and data URIs)"
    );
    let relative = percent_decode(uri).with_context(|| format!("decoding URI {uri}"))?;
    let path = base.join(relative);
    read_regular_file(&path).with_context(|| format!("reading {} (URI {uri})", path.display()))
}

/// The bytes of a regular file; a device, pipe or directory is refused before reading
/// (`/dev/zero` would be read until memory runs out, a pipe could block forever).
pub(super) fn read_regular_file(path: &Path) -> Result<Vec<u8>> {
    let metadata = std::fs::metadata(path)?;
    ensure!(
        metadata.is_file(),
        "{} is not a regular file",
        path.display()
    );
    Ok(std::fs::read(path)?)
}

/// The first characters of a possibly huge data URI, for messages.
fn shorten(uri: &str) -> String {
    uri.chars().take(48).collect::<String>() + "…"
}

/// Decodes `%XX` escapes of a URI path into UTF-8.
fn percent_decode(uri: &str) -> Result<String> {
    let bytes = uri.as_bytes();
    let mut decoded = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' {
            let hex = uri
                .get(i + 1..i + 3)
                .and_then(|h| u8::from_str_radix(h, 16).ok())
                .ok_or_else(|| anyhow!("bad percent escape at byte {i}"))?;
            decoded.push(hex);
            i += 3;
        } else {
            decoded.push(bytes[i]);
            i += 1;
        }
    }
    String::from_utf8(decoded).context("URI is not UTF-8 after percent decoding")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percent_decoding() {
        assert_eq!(percent_decode("a%20b.bin").unwrap(), "a b.bin");
        assert!(percent_decode("a%2").is_err());
        assert!(percent_decode("%ff").is_err());
    }
}
