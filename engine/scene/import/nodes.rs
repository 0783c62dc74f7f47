//! The node walk: the chosen scene's hierarchy, iterative with visited marks (a cycle or a
//! node with two parents ends the load instead of recursing), each mesh primitive instance a
//! world-space [`Shape`] with a unique name, and the lights and perspective cameras on the way.

use std::collections::HashMap;
use std::path::Path;

use anyhow::{ensure, Context, Result};
use glam::{Mat3, Mat4, Vec3};
use gltf::mesh::Mode;
use gltf::Document;

use super::document::{BufferData, LOG_TARGET};
use super::extras::{merge_slf, parse_slf};
use super::geometry::{compute_tangents, to_world, world_tangents, LocalMesh};
use super::materials::MaterialImporter;
use crate::scene::{Camera, Light, LightKind, Scene, Shape};

/// The most shapes (mesh primitive instances) a scene may have; each gets its own light field.
pub const MAX_SHAPES: usize = 1 << 16;
/// The most vertices of all shapes together (about 56 bytes each in memory).
pub const MAX_SCENE_VERTICES: usize = 1 << 26;

/// The state of one import: the document and its buffers, the scene being built, its
/// materials and textures, and the names and vertices used so far.
pub(super) struct Importer<'a> {
    document: &'a Document,
    buffers: &'a [BufferData],
    scene: Scene,
    materials: MaterialImporter<'a>,
    /// How often each shape name was used, for numbering repeats.
    shape_names: HashMap<String, usize>,
    /// Vertices of the shapes imported so far (bounded by [`MAX_SCENE_VERTICES`]).
    vertices: usize,
}

/// One node instance: its world transform and names.
struct Instance<'n> {
    node: gltf::Node<'n>,
    world: Mat4,
    name: String,
}

impl<'a> Importer<'a> {
    /// An empty scene named `file`; relative URIs resolve against `base`.
    pub(super) fn new(
        document: &'a Document,
        buffers: &'a [BufferData],
        base: &'a Path,
        file: &str,
    ) -> Self {
        Self {
            document,
            buffers,
            scene: Scene {
                name: file.to_string(),
                ..Scene::default()
            },
            materials: MaterialImporter::new(document, buffers, base),
            shape_names: HashMap::new(),
            vertices: 0,
        }
    }

    /// Imports the nodes, then hands over the scene with its materials and textures.
    pub(super) fn import(mut self) -> Result<Scene> {
        self.import_nodes()?;
        self.scene.materials = self.materials.materials;
        self.scene.textures = self.materials.textures;
        Ok(self.scene)
    }

    /// Walks the chosen scene's hierarchy, importing meshes, lights and cameras.
    fn import_nodes(&mut self) -> Result<()> {
        let document = self.document;
        let roots: Vec<gltf::Node> = match document
            .default_scene()
            .or_else(|| document.scenes().next())
        {
            Some(scene) => scene.nodes().collect(),
            None => root_nodes(document),
        };
        let mut visited = vec![false; document.nodes().len()];
        let mut stack: Vec<(gltf::Node, Mat4)> = roots
            .into_iter()
            .rev()
            .map(|n| (n, Mat4::IDENTITY))
            .collect();
        while let Some((node, parent)) = stack.pop() {
            let index = node.index();
            ensure!(
                !visited[index],
                "node {index} is reached twice (a cycle or a node with two parents)"
            );
            visited[index] = true;
            let local = Mat4::from_cols_array_2d(&node.transform().matrix());
            let world = parent * local;
            let name = node
                .name()
                .map_or_else(|| format!("node{index}"), str::to_string);
            ensure!(world.is_finite(), "node {name} has a non-finite transform");
            let children: Vec<gltf::Node> = node.children().collect();
            self.import_node(Instance { node, world, name })?;
            stack.extend(children.into_iter().rev().map(|c| (c, world)));
        }
        Ok(())
    }

    fn import_node(&mut self, instance: Instance) -> Result<()> {
        if let Some(mesh) = instance.node.mesh() {
            self.import_mesh(&instance, &mesh)?;
        }
        if let Some(light) = instance.node.light() {
            self.scene.lights.push(import_light(&instance, &light)?);
        }
        if let Some(camera) = instance.node.camera() {
            if !has_its_projection(self.document, &camera) {
                log::warn!(
                    target: LOG_TARGET,
                    "camera {} lacks the projection object its type names; skipping it",
                    camera.index()
                );
            } else if let Some(camera) = import_camera(&instance, &camera) {
                self.scene.cameras.push(camera);
            }
        }
        Ok(())
    }

    fn import_mesh(&mut self, instance: &Instance, mesh: &gltf::Mesh) -> Result<()> {
        let mesh_name = mesh
            .name()
            .map_or_else(|| format!("mesh{}", mesh.index()), str::to_string);
        let normal_matrix = Mat3::from_mat4(instance.world).inverse().transpose();
        if !normal_matrix.is_finite() {
            log::warn!(
                target: LOG_TARGET,
                "node {} has a singular transform; skipping its mesh {mesh_name}",
                instance.name
            );
            return Ok(());
        }
        for primitive in mesh.primitives() {
            let name = self.unique_name(format!(
                "{}/{mesh_name}#{}",
                instance.name,
                primitive.index()
            ));
            if !is_triangle_mode(primitive.mode()) {
                log::warn!(
                    target: LOG_TARGET,
                    "shape {name}: skipping a {:?} primitive (only triangles can be baked)",
                    primitive.mode()
                );
                continue;
            }
            ensure!(
                self.scene.shapes.len() < MAX_SHAPES,
                "the scene has more than {MAX_SHAPES} shapes (mesh primitive instances); \
                 each would get its own light field"
            );
            let Some(shape) = self
                .import_primitive(instance, mesh, &primitive, name.clone())
                .with_context(|| format!("importing shape {name}"))?
            else {
                continue;
            };
            self.vertices += shape.positions.len();
            ensure!(
                self.vertices <= MAX_SCENE_VERTICES,
                "the scene's shapes have more than {MAX_SCENE_VERTICES} vertices in all \
                 (reached at shape {name})"
            );
            self.scene.shapes.push(shape);
        }
        Ok(())
    }

    fn unique_name(&mut self, name: String) -> String {
        let count = self.shape_names.entry(name.clone()).or_insert(0);
        *count += 1;
        if *count == 1 {
            name
        } else {
            format!("{name}~{count}")
        }
    }

    fn import_primitive(
        &mut self,
        instance: &Instance,
        mesh: &gltf::Mesh,
        primitive: &gltf::Primitive,
        name: String,
    ) -> Result<Option<Shape>> {
        let slf = merge_slf(
            parse_slf(mesh.extras(), "the mesh")?,
            parse_slf(instance.node.extras(), "the node")?,
        );
        if primitive.morph_targets().len() > 0 {
            log::warn!(
                target: LOG_TARGET,
                "shape {name}: morph targets are ignored (the base mesh is baked)"
            );
        }
        let material = self.materials.material(primitive.material())?;
        let mut local = LocalMesh::read(
            primitive,
            self.document,
            self.buffers,
            MAX_SCENE_VERTICES.saturating_sub(self.vertices),
        )?;
        let total = local.triangles.len();
        let dropped = local.retain_usable_triangles(instance.world);
        if let Some(why) = dropped.describe() {
            log::warn!(
                target: LOG_TARGET,
                "shape {name}: dropped {} of {total} triangles: {why}",
                dropped.total()
            );
        }
        if local.triangles.is_empty() {
            log::warn!(
                target: LOG_TARGET,
                "shape {name}: no triangle with area is left; skipping the shape"
            );
            return Ok(None);
        }
        let mut shape = Shape {
            name,
            material,
            slf,
            ..Shape::default()
        };
        to_world(&mut shape, &local, instance.world);
        let normal_ref = self.materials.materials[material].normal_texture;
        if let Some(normal_ref) = normal_ref {
            shape.tangents = match &local.tangents {
                Some(tangents) => world_tangents(tangents, instance.world, &shape.normals),
                None => compute_tangents(&shape, normal_ref.texcoord),
            };
        }
        Ok(Some(shape))
    }
}

/// The nodes that are nobody's child, for files without scenes.
fn root_nodes(document: &Document) -> Vec<gltf::Node<'_>> {
    let mut is_child = vec![false; document.nodes().len()];
    for node in document.nodes() {
        for child in node.children() {
            is_child[child.index()] = true;
        }
    }
    document.nodes().filter(|n| !is_child[n.index()]).collect()
}

fn is_triangle_mode(mode: Mode) -> bool {
    matches!(
        mode,
        Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan
    )
}

/// A light, or an error naming it when its intensity or colour is not finite (a light of
/// infinite power has no sane bake).
fn import_light(instance: &Instance, light: &gltf::khr_lights_punctual::Light) -> Result<Light> {
    use gltf::khr_lights_punctual::Kind;
    let kind = match light.kind() {
        Kind::Point => LightKind::Point,
        Kind::Directional => LightKind::Directional,
        Kind::Spot {
            inner_cone_angle,
            outer_cone_angle,
        } => LightKind::Spot {
            inner_cone: inner_cone_angle,
            outer_cone: outer_cone_angle,
        },
    };
    let name = light
        .name()
        .map_or_else(|| instance.name.clone(), str::to_string);
    let intensity = Vec3::from(light.color()) * light.intensity();
    ensure!(
        intensity.is_finite(),
        "light {name}: color × intensity {intensity} is not finite"
    );
    Ok(Light {
        name,
        kind,
        position: instance.world.transform_point3(Vec3::ZERO),
        direction: instance
            .world
            .transform_vector3(Vec3::NEG_Z)
            .try_normalize()
            .unwrap_or(Vec3::NEG_Z),
        intensity,
        range: light.range(),
    })
}

/// Whether the camera's JSON has the `perspective` or `orthographic` object its `type` names
/// (`Camera::projection` unwraps it; the validation only asks for one of the two).
fn has_its_projection(document: &Document, camera: &gltf::Camera) -> bool {
    use gltf::json::camera::Type;
    use gltf::json::validation::Checked;
    let json = &document.as_json().cameras[camera.index()];
    match json.type_ {
        Checked::Valid(Type::Perspective) => json.perspective.is_some(),
        Checked::Valid(Type::Orthographic) => json.orthographic.is_some(),
        Checked::Invalid => false,
    }
}

/// A perspective camera with the node's scale removed; orthographic cameras are skipped with
/// a warning (the renderers are perspective only).
fn import_camera(instance: &Instance, camera: &gltf::Camera) -> Option<Camera> {
    let name = camera
        .name()
        .map_or_else(|| instance.name.clone(), str::to_string);
    match camera.projection() {
        gltf::camera::Projection::Orthographic(_) => {
            log::warn!(
                target: LOG_TARGET,
                "camera {name} is orthographic; skipping it (perspective only)"
            );
            None
        }
        gltf::camera::Projection::Perspective(p) => {
            let (_, rotation, translation) = instance.world.to_scale_rotation_translation();
            let world_from_camera =
                Mat4::from_rotation_translation(rotation.normalize(), translation);
            if !world_from_camera.is_finite() {
                log::warn!(
                    target: LOG_TARGET,
                    "camera {name} has a singular transform; skipping it"
                );
                return None;
            }
            let yfov = p.yfov();
            if !(yfov > 0.0 && yfov < std::f32::consts::PI) {
                log::warn!(
                    target: LOG_TARGET,
                    "camera {name} has a field of view of {yfov} rad; skipping it"
                );
                return None;
            }
            Some(Camera {
                name,
                world_from_camera,
                yfov: p.yfov(),
                aspect: p.aspect_ratio(),
                znear: p.znear(),
                zfar: p.zfar(),
            })
        }
    }
}
