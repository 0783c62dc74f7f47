//! The per-shape settings in glTF `extras.slf` (DESIGN §1), on a mesh or its node.

use anyhow::{anyhow, bail, Context, Result};

use crate::scene::SlfOverrides;

/// Node keys override mesh keys.
pub(super) fn merge_slf(mesh: SlfOverrides, node: SlfOverrides) -> SlfOverrides {
    SlfOverrides {
        x: node.x.or(mesh.x),
        y: node.y.or(mesh.y),
        z: node.z.or(mesh.z),
        w: node.w.or(mesh.w),
        s: node.s.or(mesh.s),
        k: node.k.or(mesh.k),
        clusters: node.clusters.or(mesh.clusters),
    }
}

/// Reads `extras.slf` (DESIGN §1): every key one of x, y, z, w, s, k, clusters with a positive
/// integer value; `owner` names the node or mesh in errors.
pub(super) fn parse_slf(extras: &gltf::json::Extras, owner: &str) -> Result<SlfOverrides> {
    let mut slf = SlfOverrides::default();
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
        let n = v
            .as_u64()
            .filter(|&n| n > 0)
            .and_then(|n| u32::try_from(n).ok())
            .ok_or_else(|| anyhow!("{owner}: extras.slf.{key} = {v} is not a positive integer"))?;
        let field = match key.as_str() {
            "x" => &mut slf.x,
            "y" => &mut slf.y,
            "z" => &mut slf.z,
            "w" => &mut slf.w,
            "s" => &mut slf.s,
            "k" => &mut slf.k,
            "clusters" => &mut slf.clusters,
            _ => bail!("{owner}: unknown key extras.slf.{key} (x, y, z, w, s, k, clusters)"),
        };
        *field = Some(n);
    }
    Ok(slf)
}
