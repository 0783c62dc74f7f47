//! The per-shape settings in glTF `extras.slf` (DESIGN §1), on a mesh or its node.

use anyhow::{anyhow, bail, Context, Result};

use crate::slf::settings::{parse_map, SettingsOverrides, EXTRAS_KEYS};

/// Node keys override mesh keys.
pub(super) fn merge_slf(mesh: SettingsOverrides, node: SettingsOverrides) -> SettingsOverrides {
    node.or(mesh)
}

/// Reads `extras.slf` (DESIGN §1): every key one of [`EXTRAS_KEYS`] (x, y, z, w, s, k,
/// clusters) with a positive integer value, and `map` with a direction map's name; `owner`
/// names the node or mesh in errors.
pub(super) fn parse_slf(extras: &gltf::json::Extras, owner: &str) -> Result<SettingsOverrides> {
    let mut slf = SettingsOverrides::default();
    let Some(raw) = extras else {
        return Ok(slf);
    };
    let extras: serde_json::Value = serde_json::from_str(raw.get())
        .with_context(|| format!("{owner}: extras are not valid JSON"))?;
    let Some(value) = extras.get("slf") else {
        return Ok(slf);
    };
    let object = value
        .as_object()
        .ok_or_else(|| anyhow!("{owner}: extras.slf is not an object"))?;
    for (key, v) in object {
        if key == "map" {
            let name = v
                .as_str()
                .ok_or_else(|| anyhow!("{owner}: extras.slf.map = {v} is not a map's name"))?;
            slf.map = Some(parse_map(name).map_err(|e| anyhow!("{owner}: extras.slf.map: {e}"))?);
            continue;
        }
        let n = v
            .as_u64()
            .filter(|&n| n > 0)
            .and_then(|n| u32::try_from(n).ok())
            .ok_or_else(|| anyhow!("{owner}: extras.slf.{key} = {v} is not a positive integer"))?;
        let field = Some(key.as_str())
            .filter(|key| EXTRAS_KEYS.contains(key))
            .and_then(|key| slf.field_mut(key));
        let Some(field) = field else {
            bail!("{owner}: unknown key extras.slf.{key} (x, y, z, w, s, k, clusters, map)");
        };
        *field = Some(n);
    }
    Ok(slf)
}
