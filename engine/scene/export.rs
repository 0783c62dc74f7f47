//! glTF 2.0 export of a [`Scene`] (`.gltf` with an embedded base64 buffer, or `.glb`), so the
//! built-in scene and scenes edited in code can be opened elsewhere and loaded back.
//!
//! What [`super::import::load`] reads back equals what was written: shapes are already in
//! world space, so each becomes a primitive on an untransformed node; consecutive shapes named
//! `node/mesh#k` with the same node and mesh share one node and mesh (other names use the whole
//! name for both). Materials keep their extensions (`KHR_materials_emissive_strength` when the
//! emission exceeds 1, specular, IOR, transmission, `KHR_texture_transform` as offset,
//! rotation and scale: a sheared transform cannot be expressed and is written approximately,
//! with a warning). Textures become embedded PNGs: sRGB-encoded again where a material uses
//! them as colour (base colour, emissive, specular colour), as stored where it uses them as
//! data, and twice when it uses them both ways (as the importer splits them); 8 bits per
//! channel when that is lossless (values on the 8-bit grid), else 16. Lights and cameras are nodes with their transform.
//!
//! The file is written atomically (`files::write_bytes_atomically`: a temporary file beside it,
//! then a rename), so an error never leaves a half-written file in place of an existing one,
//! and a full disk gets the same message as every other output.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use anyhow::{anyhow, bail, ensure, Context, Result};
use glam::{Affine2, Mat2, Quat, Vec2, Vec3, Vec4};
use serde_json::{json, Map, Value};

use super::texture::linear_to_srgb;
use super::{
    AlphaMode, Camera, Light, LightKind, Material, Scene, Shape, Texture, TextureRef, Wrap,
};
use crate::slf::settings::{SettingsOverrides, EXTRAS_KEYS};

/// Writes `scene` as glTF 2.0: binary when `path` ends in `.glb`, JSON with an embedded
/// buffer when it ends in `.gltf`.
pub fn export(scene: &Scene, path: &Path) -> Result<()> {
    let file = path.display();
    let binary = match path.extension().and_then(|e| e.to_str()) {
        Some(e) if e.eq_ignore_ascii_case("glb") => true,
        Some(e) if e.eq_ignore_ascii_case("gltf") => false,
        _ => bail!("exporting {file}: the file name must end in .gltf or .glb"),
    };
    let mut writer = DocumentWriter::default();
    let mut document = writer
        .document(scene)
        .with_context(|| format!("exporting scene {} to {file}", scene.name))?;
    let bytes = if binary {
        glb_bytes(&document, &writer.bin)?
    } else {
        embed_buffer(&mut document, &writer.bin);
        serde_json::to_vec_pretty(&document).context("serialising glTF JSON")?
    };
    crate::files::write_bytes_atomically(path, &bytes)
}

/// Collects the binary buffer, buffer views and accessors while the JSON is built.
#[derive(Default)]
struct DocumentWriter {
    bin: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
    extensions: BTreeSet<&'static str>,
    /// (scene texture, stored as sRGB) → glTF texture index.
    texture_slots: BTreeMap<(usize, bool), usize>,
}

/// glTF component types and buffer-view targets.
const FLOAT: u32 = 5126;
const UNSIGNED_INT: u32 = 5125;
const ARRAY_BUFFER: u32 = 34962;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;

impl DocumentWriter {
    /// The whole glTF JSON of `scene`; the binary data it refers to collects in `self.bin`.
    fn document(&mut self, scene: &Scene) -> Result<Value> {
        let (nodes, meshes) = self.nodes(scene)?;
        let lights: Vec<Value> = scene.lights.iter().map(light_json).collect();
        let cameras: Vec<Value> = scene.cameras.iter().map(camera_json).collect();
        let (textures, samplers, images) = self.textures(scene)?;
        let materials = scene
            .materials
            .iter()
            .map(|m| self.material(m))
            .collect::<Result<Vec<_>>>()?;
        if !lights.is_empty() {
            self.extensions.insert("KHR_lights_punctual");
        }
        let mut root = Map::new();
        root.insert(
            "asset".into(),
            json!({ "version": "2.0", "generator": "slfvk" }),
        );
        root.insert("scene".into(), json!(0));
        root.insert(
            "scenes".into(),
            json!([{ "nodes": (0..nodes.len()).collect::<Vec<_>>() }]),
        );
        insert_array(&mut root, "nodes", nodes);
        insert_array(&mut root, "meshes", meshes);
        insert_array(&mut root, "materials", materials);
        insert_array(&mut root, "textures", textures);
        insert_array(&mut root, "samplers", samplers);
        insert_array(&mut root, "images", images);
        insert_array(&mut root, "cameras", cameras);
        self.insert_buffers_and_extensions(&mut root, lights);
        Ok(Value::Object(root))
    }

    /// The nodes (one per shape group, then one per light and one per camera) and the meshes
    /// of the shape groups.
    fn nodes(&mut self, scene: &Scene) -> Result<(Vec<Value>, Vec<Value>)> {
        let mut nodes = Vec::new();
        let mut meshes = Vec::new();
        for group in group_shapes(&scene.shapes) {
            let mesh = self.mesh(&group)?;
            let mut node = json!({ "name": group.node, "mesh": meshes.len() });
            if let Some(slf) = slf_json(&group.shapes[0].slf) {
                node["extras"] = json!({ "slf": slf });
            }
            meshes.push(mesh);
            nodes.push(node);
        }
        for (i, light) in scene.lights.iter().enumerate() {
            nodes.push(light_node(light, i));
        }
        for (i, camera) in scene.cameras.iter().enumerate() {
            nodes.push(json!({
                "name": camera.name,
                "camera": i,
                "matrix": camera.world_from_camera.to_cols_array(),
            }));
        }
        Ok((nodes, meshes))
    }

    /// The accessors, buffer views and buffer collected so far, the lights extension, and the
    /// extensions used.
    fn insert_buffers_and_extensions(&mut self, root: &mut Map<String, Value>, lights: Vec<Value>) {
        insert_array(root, "accessors", std::mem::take(&mut self.accessors));
        insert_array(root, "bufferViews", std::mem::take(&mut self.views));
        if !self.bin.is_empty() {
            root.insert("buffers".into(), json!([{ "byteLength": self.bin.len() }]));
        }
        if !lights.is_empty() {
            root.insert(
                "extensions".into(),
                json!({ "KHR_lights_punctual": { "lights": lights } }),
            );
        }
        let used: Vec<&str> = self.extensions.iter().copied().collect();
        insert_array(
            root,
            "extensionsUsed",
            used.into_iter().map(Value::from).collect(),
        );
    }

    fn mesh(&mut self, group: &ShapeGroup) -> Result<Value> {
        let primitives = group
            .shapes
            .iter()
            .map(|shape| {
                check_shape(shape).with_context(|| format!("shape {}", shape.name))?;
                Ok(self.primitive(shape))
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(json!({ "name": group.mesh, "primitives": primitives }))
    }

    fn primitive(&mut self, shape: &Shape) -> Value {
        let mut attributes = Map::new();
        let positions: Vec<f32> = shape.positions.iter().flat_map(|p| p.to_array()).collect();
        let position = self.float_accessor(&positions, 3, true);
        attributes.insert("POSITION".into(), json!(position));
        if !shape.normals.is_empty() {
            let normals: Vec<f32> = shape.normals.iter().flat_map(|n| n.to_array()).collect();
            attributes.insert(
                "NORMAL".into(),
                json!(self.float_accessor(&normals, 3, false)),
            );
        }
        if !shape.tangents.is_empty() {
            let tangents: Vec<f32> = shape.tangents.iter().flat_map(|t| t.to_array()).collect();
            attributes.insert(
                "TANGENT".into(),
                json!(self.float_accessor(&tangents, 4, false)),
            );
        }
        for (set, uvs) in [&shape.uv0, &shape.uv1].into_iter().enumerate() {
            if !uvs.is_empty() {
                let uvs: Vec<f32> = uvs.iter().flat_map(|uv| uv.to_array()).collect();
                let accessor = self.float_accessor(&uvs, 2, false);
                attributes.insert(format!("TEXCOORD_{set}"), json!(accessor));
            }
        }
        json!({
            "attributes": attributes,
            "indices": self.index_accessor(&shape.triangles),
            "material": shape.material,
            "mode": 4,
        })
    }

    /// Appends bytes (4-byte aligned) as a buffer view and returns its index.
    fn view(&mut self, bytes: &[u8], target: Option<u32>) -> usize {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let mut view =
            json!({ "buffer": 0, "byteOffset": self.bin.len(), "byteLength": bytes.len() });
        if let Some(target) = target {
            view["target"] = json!(target);
        }
        self.bin.extend_from_slice(bytes);
        self.views.push(view);
        self.views.len() - 1
    }

    /// A float accessor of `dims`-component vectors (`VEC2/3/4`), with bounds when asked.
    fn float_accessor(&mut self, components: &[f32], dims: usize, bounds: bool) -> usize {
        let bytes: Vec<u8> = components.iter().flat_map(|c| c.to_le_bytes()).collect();
        let view = self.view(&bytes, Some(ARRAY_BUFFER));
        let mut accessor = json!({
            "bufferView": view,
            "componentType": FLOAT,
            "count": components.len() / dims,
            "type": format!("VEC{dims}"),
        });
        if bounds && !components.is_empty() {
            let (min, max) = component_bounds(components, dims);
            accessor["min"] = json!(min);
            accessor["max"] = json!(max);
        }
        self.accessors.push(accessor);
        self.accessors.len() - 1
    }

    fn index_accessor(&mut self, triangles: &[[u32; 3]]) -> usize {
        let bytes: Vec<u8> = triangles
            .iter()
            .flatten()
            .flat_map(|i| i.to_le_bytes())
            .collect();
        let view = self.view(&bytes, Some(ELEMENT_ARRAY_BUFFER));
        self.accessors.push(json!({
            "bufferView": view,
            "componentType": UNSIGNED_INT,
            "count": triangles.len() * 3,
            "type": "SCALAR",
        }));
        self.accessors.len() - 1
    }

    fn material(&mut self, m: &Material) -> Result<Value> {
        let mut pbr = json!({
            "baseColorFactor": m.base_color.to_array(),
            "metallicFactor": m.metallic,
            "roughnessFactor": m.roughness,
        });
        self.set_texture(&mut pbr, "baseColorTexture", m.base_color_texture.as_ref());
        self.set_texture(
            &mut pbr,
            "metallicRoughnessTexture",
            m.metallic_roughness_texture.as_ref(),
        );
        let strength = m.emissive.max_element();
        let (factor, strength) = if strength > 1.0 {
            (m.emissive / strength, Some(strength))
        } else {
            (m.emissive, None)
        };
        let mut material = json!({
            "name": m.name,
            "pbrMetallicRoughness": pbr,
            "emissiveFactor": factor.to_array(),
            "doubleSided": m.double_sided,
        });
        self.set_texture(
            &mut material,
            "emissiveTexture",
            m.emissive_texture.as_ref(),
        );
        self.set_texture(&mut material, "normalTexture", m.normal_texture.as_ref());
        match m.alpha_mode {
            AlphaMode::Opaque => {}
            AlphaMode::Mask(cutoff) => {
                material["alphaMode"] = json!("MASK");
                material["alphaCutoff"] = json!(cutoff);
            }
            AlphaMode::Blend => material["alphaMode"] = json!("BLEND"),
        }
        if m.normal_texture.is_some() {
            material["normalTexture"]["scale"] = json!(m.normal_scale);
        }
        let extensions = self.material_extensions(m, strength);
        if !extensions.is_empty() {
            material["extensions"] = Value::Object(extensions);
        }
        Ok(material)
    }

    /// The material extensions whose values differ from their defaults.
    fn material_extensions(&mut self, m: &Material, strength: Option<f32>) -> Map<String, Value> {
        let mut extensions = Map::new();
        if let Some(strength) = strength {
            extensions.insert(
                "KHR_materials_emissive_strength".into(),
                json!({ "emissiveStrength": strength }),
            );
        }
        if m.ior != 1.5 {
            extensions.insert("KHR_materials_ior".into(), json!({ "ior": m.ior }));
        }
        let specular_used = m.specular != 1.0
            || m.specular_color != Vec3::ONE
            || m.specular_texture.is_some()
            || m.specular_color_texture.is_some();
        if specular_used {
            let mut specular = json!({
                "specularFactor": m.specular,
                "specularColorFactor": m.specular_color.to_array(),
            });
            self.set_texture(
                &mut specular,
                "specularTexture",
                m.specular_texture.as_ref(),
            );
            self.set_texture(
                &mut specular,
                "specularColorTexture",
                m.specular_color_texture.as_ref(),
            );
            extensions.insert("KHR_materials_specular".into(), specular);
        }
        if m.transmission != 0.0 || m.transmission_texture.is_some() {
            let mut transmission = json!({ "transmissionFactor": m.transmission });
            self.set_texture(
                &mut transmission,
                "transmissionTexture",
                m.transmission_texture.as_ref(),
            );
            extensions.insert("KHR_materials_transmission".into(), transmission);
        }
        for name in extensions.keys() {
            if let Some(known) = super::import::SUPPORTED_EXTENSIONS
                .iter()
                .find(|e| *e == name)
            {
                self.extensions.insert(known);
            }
        }
        extensions
    }

    /// Sets `object[key]` to a textureInfo for `texture` when there is one.
    fn set_texture(&mut self, object: &mut Value, key: &str, texture: Option<&TextureRef>) {
        if let Some(texture) = texture {
            let slot = (texture.texture, is_colour_slot(key));
            // Every reference has a slot: `textures` ran first and checked the indices.
            let index = self
                .texture_slots
                .get(&slot)
                .copied()
                .unwrap_or(texture.texture);
            let mut info = json!({ "index": index, "texCoord": texture.texcoord });
            if texture.transform != Affine2::IDENTITY {
                info["extensions"] =
                    json!({ "KHR_texture_transform": transform_json(&texture.transform) });
                self.extensions.insert("KHR_texture_transform");
            }
            object[key] = info;
        }
    }

    /// glTF textures, samplers and images: one of each per scene texture and colour space it
    /// is used in (sRGB-encoded for colour slots, as stored otherwise; unused ones as stored).
    fn textures(&mut self, scene: &Scene) -> Result<(Vec<Value>, Vec<Value>, Vec<Value>)> {
        let uses = texture_uses(scene);
        if let Some(&(missing, _)) = uses.iter().find(|(t, _)| *t >= scene.textures.len()) {
            bail!(
                "a material refers to texture {missing}, but there are {}",
                scene.textures.len()
            );
        }
        let (mut textures, mut samplers, mut images) = (Vec::new(), Vec::new(), Vec::new());
        for (i, texture) in scene.textures.iter().enumerate() {
            let spaces = match (uses.contains(&(i, true)), uses.contains(&(i, false))) {
                (true, true) => vec![true, false],
                (true, false) => vec![true],
                _ => vec![false],
            };
            for srgb in spaces {
                let png = encode_png(texture, srgb)
                    .with_context(|| format!("encoding texture {}", texture.name))?;
                let view = self.view(&png, None);
                let index = textures.len();
                images.push(
                    json!({ "name": texture.name, "bufferView": view, "mimeType": "image/png" }),
                );
                let filter = if texture.linear { 9729 } else { 9728 };
                samplers.push(json!({
                    "magFilter": filter,
                    "minFilter": filter,
                    "wrapS": wrap_code(texture.wrap[0]),
                    "wrapT": wrap_code(texture.wrap[1]),
                }));
                textures.push(json!({ "name": texture.name, "source": index, "sampler": index }));
                self.texture_slots.insert((i, srgb), index);
            }
        }
        Ok((textures, samplers, images))
    }
}

/// Shapes that share a node and a mesh in the file.
struct ShapeGroup<'s> {
    node: String,
    mesh: String,
    shapes: Vec<&'s Shape>,
}

/// Groups consecutive shapes whose names share `node/mesh`.
fn group_shapes(shapes: &[Shape]) -> Vec<ShapeGroup<'_>> {
    let mut groups: Vec<ShapeGroup> = Vec::new();
    for shape in shapes {
        let (node, mesh) = split_shape_name(&shape.name);
        match groups.last_mut() {
            Some(g) if g.node == node && g.mesh == mesh && g.shapes[0].slf == shape.slf => {
                g.shapes.push(shape)
            }
            _ => groups.push(ShapeGroup {
                node,
                mesh,
                shapes: vec![shape],
            }),
        }
    }
    groups
}

/// `node/mesh#primitive[~n]` → (node, mesh); other names → (name, name).
fn split_shape_name(name: &str) -> (String, String) {
    name.rsplit_once('#')
        .and_then(|(prefix, _)| prefix.split_once('/'))
        .map_or_else(
            || (name.to_string(), name.to_string()),
            |(node, mesh)| (node.to_string(), mesh.to_string()),
        )
}

/// Refuses shapes whose arrays disagree, so no broken file is written.
fn check_shape(shape: &Shape) -> Result<()> {
    let n = shape.positions.len();
    ensure!(n > 0, "has no vertices");
    for (what, len) in [
        ("normals", shape.normals.len()),
        ("tangents", shape.tangents.len()),
        ("uv0", shape.uv0.len()),
        ("uv1", shape.uv1.len()),
    ] {
        ensure!(len == 0 || len == n, "has {len} {what} for {n} vertices");
    }
    if let Some(t) = shape
        .triangles
        .iter()
        .find(|t| t.iter().any(|&i| i as usize >= n))
    {
        bail!("triangle {t:?} indexes past its {n} vertices");
    }
    Ok(())
}

fn component_bounds(components: &[f32], dims: usize) -> (Vec<f32>, Vec<f32>) {
    let mut min = vec![f32::INFINITY; dims];
    let mut max = vec![f32::NEG_INFINITY; dims];
    for element in components.chunks_exact(dims) {
        for (c, &v) in element.iter().enumerate() {
            min[c] = min[c].min(v);
            max[c] = max[c].max(v);
        }
    }
    (min, max)
}

/// The `extras.slf` object of `slf`: the keys the importer reads ([`EXTRAS_KEYS`]) that are
/// set; `None` when none is.
fn slf_json(slf: &SettingsOverrides) -> Option<Value> {
    let object: Map<String, Value> = slf
        .fields()
        .into_iter()
        .filter(|(key, _)| EXTRAS_KEYS.contains(key))
        .filter_map(|(key, value)| value.map(|v| (key.to_string(), json!(v))))
        .chain(slf.map.map(|m| ("map".to_string(), json!(m.name()))))
        .collect();
    (!object.is_empty()).then_some(Value::Object(object))
}

/// Offset, rotation and scale of an affine UV transform (inverse of the importer's
/// `T · R · S`); warns when the transform has a shear that the extension cannot express.
fn transform_json(transform: &Affine2) -> Value {
    let m = transform.matrix2;
    let rotation = (-m.x_axis.y).atan2(m.x_axis.x);
    let (sin, cos) = rotation.sin_cos();
    let scale = Vec2::new(m.x_axis.length(), m.y_axis.dot(Vec2::new(sin, cos)));
    let rebuilt =
        Mat2::from_cols(Vec2::new(cos, -sin), Vec2::new(sin, cos)) * Mat2::from_diagonal(scale);
    if !rebuilt.abs_diff_eq(m, 1e-5) {
        log::warn!("a texture transform has a shear; exported without it");
    }
    json!({
        "offset": transform.translation.to_array(),
        "rotation": rotation,
        "scale": scale.to_array(),
    })
}

fn light_json(light: &Light) -> Value {
    let peak = light.intensity.max_element();
    let (color, intensity) = if peak > 0.0 {
        (light.intensity / peak, peak)
    } else {
        (Vec3::ONE, 0.0)
    };
    let mut value = json!({
        "name": light.name,
        "color": color.to_array(),
        "intensity": intensity,
    });
    match light.kind {
        LightKind::Point => value["type"] = json!("point"),
        LightKind::Directional => value["type"] = json!("directional"),
        LightKind::Spot {
            inner_cone,
            outer_cone,
        } => {
            value["type"] = json!("spot");
            value["spot"] = json!({ "innerConeAngle": inner_cone, "outerConeAngle": outer_cone });
        }
    }
    if let Some(range) = light.range {
        value["range"] = json!(range);
    }
    value
}

/// A node placing light `index` at its position, its −Z along its direction.
fn light_node(light: &Light, index: usize) -> Value {
    let direction = light.direction.try_normalize().unwrap_or(Vec3::NEG_Z);
    let rotation = Quat::from_rotation_arc(Vec3::NEG_Z, direction);
    json!({
        "name": light.name,
        "translation": light.position.to_array(),
        "rotation": rotation.to_array(),
        "extensions": { "KHR_lights_punctual": { "light": index } },
    })
}

fn camera_json(camera: &Camera) -> Value {
    let mut perspective = json!({ "yfov": camera.yfov, "znear": camera.znear });
    if let Some(aspect) = camera.aspect {
        perspective["aspectRatio"] = json!(aspect);
    }
    if let Some(zfar) = camera.zfar {
        perspective["zfar"] = json!(zfar);
    }
    json!({ "name": camera.name, "type": "perspective", "perspective": perspective })
}

fn wrap_code(wrap: Wrap) -> u32 {
    match wrap {
        Wrap::Repeat => 10497,
        Wrap::MirroredRepeat => 33648,
        Wrap::ClampToEdge => 33071,
    }
}

/// Whether a textureInfo key holds colour (sRGB in the file): base colour, emissive and
/// specular colour.
fn is_colour_slot(key: &str) -> bool {
    matches!(
        key,
        "baseColorTexture" | "emissiveTexture" | "specularColorTexture"
    )
}

/// (texture, used as colour) for every texture reference of every material.
fn texture_uses(scene: &Scene) -> BTreeSet<(usize, bool)> {
    scene
        .materials
        .iter()
        .flat_map(|m| {
            [
                (m.base_color_texture, true),
                (m.emissive_texture, true),
                (m.specular_color_texture, true),
                (m.metallic_roughness_texture, false),
                (m.normal_texture, false),
                (m.specular_texture, false),
                (m.transmission_texture, false),
            ]
        })
        .filter_map(|(r, colour)| r.map(|r| (r.texture, colour)))
        .collect()
}

/// A texture as RGBA PNG: 8-bit when every encoded value lies on the 8-bit grid, else 16-bit.
fn encode_png(texture: &Texture, srgb: bool) -> Result<Vec<u8>> {
    ensure!(
        texture.width > 0 && texture.height > 0,
        "texture is empty ({}×{})",
        texture.width,
        texture.height
    );
    let expected = texture.width as usize * texture.height as usize;
    ensure!(
        texture.texels.len() == expected,
        "has {} texels for {}×{}",
        texture.texels.len(),
        texture.width,
        texture.height
    );
    let encoded: Vec<f32> = texture
        .texels
        .iter()
        .flat_map(|&t| encode_texel(t, srgb).to_array())
        .collect();
    let eight_bit = encoded
        .iter()
        .all(|&e| ((e * 255.0) - (e * 255.0).round()).abs() < 1e-3);
    let (depth, data): (png::BitDepth, Vec<u8>) = if eight_bit {
        (
            png::BitDepth::Eight,
            encoded.iter().map(|&e| (e * 255.0).round() as u8).collect(),
        )
    } else {
        let words = encoded.iter().map(|&e| (e * 65535.0).round() as u16);
        (
            png::BitDepth::Sixteen,
            words.flat_map(u16::to_be_bytes).collect(),
        )
    };
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, texture.width, texture.height);
    encoder.set_color(png::ColorType::Rgba);
    encoder.set_depth(depth);
    let mut writer = encoder.write_header().context("writing the PNG header")?;
    writer.write_image_data(&data).context("writing PNG data")?;
    writer.finish().context("finishing the PNG")?;
    Ok(out)
}

/// A linear texel as stored in the file: RGB sRGB-encoded for colour textures, clamped.
fn encode_texel(t: Vec4, srgb: bool) -> Vec4 {
    let t = t.clamp(Vec4::ZERO, Vec4::ONE);
    if srgb {
        Vec4::new(
            linear_to_srgb(t.x),
            linear_to_srgb(t.y),
            linear_to_srgb(t.z),
            t.w,
        )
    } else {
        t
    }
}

fn insert_array(root: &mut Map<String, Value>, key: &str, items: Vec<Value>) {
    if !items.is_empty() {
        root.insert(key.into(), Value::Array(items));
    }
}

/// Puts the binary buffer into the JSON as a base64 data URI.
fn embed_buffer(document: &mut Value, bin: &[u8]) {
    if !bin.is_empty() {
        let uri = format!(
            "data:application/octet-stream;base64,{}",
            base64::encode(bin)
        );
        document["buffers"][0]["uri"] = json!(uri);
    }
}

/// A GLB container: header, JSON chunk (space-padded), BIN chunk (zero-padded).
fn glb_bytes(document: &Value, bin: &[u8]) -> Result<Vec<u8>> {
    let mut json = serde_json::to_vec(document).context("serialising glTF JSON")?;
    while !json.len().is_multiple_of(4) {
        json.push(b' ');
    }
    let mut bin = bin.to_vec();
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let bin_chunk = if bin.is_empty() { 0 } else { 8 + bin.len() };
    let total = u32::try_from(12 + 8 + json.len() + bin_chunk)
        .map_err(|_| anyhow!("the scene is too large for a GLB file (over 4 GiB)"))?;
    let mut out = Vec::with_capacity(total as usize);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&total.to_le_bytes());
    out.extend_from_slice(&(json.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&json);
    if !bin.is_empty() {
        out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
        out.extend_from_slice(b"BIN\0");
        out.extend_from_slice(&bin);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shape_names_split_into_node_and_mesh() {
        assert_eq!(split_shape_name("a/b#0"), ("a".into(), "b".into()));
        assert_eq!(split_shape_name("a/b/c#1~2"), ("a".into(), "b/c".into()));
        assert_eq!(split_shape_name("plain"), ("plain".into(), "plain".into()));
    }

    #[test]
    fn transform_decomposes_into_offset_rotation_scale() {
        let rotation = 0.3f32;
        let (sin, cos) = rotation.sin_cos();
        let scale = Vec2::new(2.0, 0.5);
        let matrix =
            Mat2::from_cols(Vec2::new(cos, -sin), Vec2::new(sin, cos)) * Mat2::from_diagonal(scale);
        let value = transform_json(&Affine2::from_mat2_translation(matrix, Vec2::new(0.1, 0.2)));
        assert!((value["rotation"].as_f64().unwrap() - 0.3).abs() < 1e-6);
        assert!((value["scale"][0].as_f64().unwrap() - 2.0).abs() < 1e-6);
        assert!((value["scale"][1].as_f64().unwrap() - 0.5).abs() < 1e-6);
    }
}
