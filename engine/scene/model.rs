//! The scene as every later stage sees it: world-space triangle shapes (one per glTF mesh
//! primitive instance), metallic-roughness materials with their extensions, decoded linear
//! textures, punctual lights and cameras. Importers produce it; nothing downstream sees glTF.
//!
//! Units (DESIGN §5): linear RGB radiance; `emissive` is emitted radiance
//! (`emissiveFactor × KHR_materials_emissive_strength`, times the emissive texture); point and
//! spot intensity is radiant intensity [W/sr], directional intensity is irradiance [W/m²].

use super::environment::Environment;
use std::fmt;

use crate::slf::settings::SettingsOverrides;
use glam::{Affine2, Mat4, Vec2, Vec3, Vec4};

/// A whole scene.
#[derive(Clone, Debug, Default)]
pub struct Scene {
    /// Where it came from (file name, or `built-in`), for messages.
    pub name: String,
    pub shapes: Vec<Shape>,
    pub materials: Vec<Material>,
    pub textures: Vec<Texture>,
    pub lights: Vec<Light>,
    pub cameras: Vec<Camera>,
    /// What escaping rays see (`--env`); `None`: black. A scene loaded without any light gets
    /// [`Environment::WHITE`] (see `pipeline::load_scene`).
    pub environment: Option<Environment>,
}

impl Scene {
    /// Whether anything in the scene itself emits: an emissive material on a triangle with
    /// area, or a punctual light with non-zero intensity (the environment not counted).
    pub fn has_light(&self) -> bool {
        let emitting = self.shapes.iter().any(|s| {
            self.materials[s.material].is_emissive()
                && (0..s.triangles.len()).any(|t| {
                    let [a, b, c] = s.triangle(t);
                    (b - a).cross(c - a).length_squared() > 0.0
                })
        });
        emitting || self.lights.iter().any(|l| l.intensity.max_element() > 0.0)
    }
}

/// One mesh primitive instance, in world space, with indexed triangles.
#[derive(Clone, Debug, Default)]
pub struct Shape {
    /// Unique within the scene: `node/mesh#primitive` (numbered when names repeat).
    pub name: String,
    /// Index into [`Scene::materials`].
    pub material: usize,
    pub positions: Vec<Vec3>,
    /// Unit shading normals (computed area-weighted when the file has none).
    pub normals: Vec<Vec3>,
    /// World tangents with handedness in `w` (glTF convention); empty unless the material has
    /// a normal texture.
    pub tangents: Vec<Vec4>,
    /// `TEXCOORD_0` and `TEXCOORD_1`; empty when absent.
    pub uv0: Vec<Vec2>,
    pub uv1: Vec<Vec2>,
    pub triangles: Vec<[u32; 3]>,
    /// Per-shape SLF settings from glTF `extras.slf` (DESIGN §1: `{"slf": {"x":256, "y":256,
    /// "z":64, "w":32, "s":5, "k":8, "clusters":256}}`); `None` leaves the choice to the
    /// planner.
    pub slf: SettingsOverrides,
    /// Set when the asset's lightmap set was unusable and `uv1` was generated
    /// ([`super::lightmap`]): why, and the chart count, for the plan to report.
    pub generated_lightmap: Option<GeneratedLightmap>,
}

impl Shape {
    /// The lightmap UV set the bake parameterises over: `TEXCOORD_1` if present, else
    /// `TEXCOORD_0` (DESIGN §1); empty when the shape has neither.
    pub fn lightmap_uvs(&self) -> &[Vec2] {
        if self.uv1.is_empty() {
            &self.uv0
        } else {
            &self.uv1
        }
    }

    /// The glTF name of [`Shape::lightmap_uvs`]'s set, for messages.
    pub fn lightmap_set_name(&self) -> &'static str {
        if self.uv1.is_empty() {
            "TEXCOORD_0"
        } else {
            "TEXCOORD_1"
        }
    }

    /// The three corner positions of triangle `i`.
    pub fn triangle(&self, i: usize) -> [Vec3; 3] {
        self.triangles[i].map(|v| self.positions[v as usize])
    }
}

/// Why a shape's lightmap UVs were generated ([`super::lightmap`]), and how many charts the
/// atlas has.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct GeneratedLightmap {
    /// What was wrong with the asset's set, e.g. `TEXCOORD_0 tiles (23 of 673 coordinates
    /// outside [0, 1]²)`.
    pub reason: String,
    pub charts: u32,
    /// The page side the atlas was packed for with [`super::lightmap::PADDING`] texels of
    /// padding: at X, Y ≥ `page` every chart has ≥ 2 texels of its own gutter on each side,
    /// so the planner bakes the shape at no less.
    pub page: u32,
}

impl fmt::Display for GeneratedLightmap {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}: generated lightmap UVs, {} charts packed for {}² (gutters of ≥ 2 texels at X×Y ≥ {}²)",
            self.reason, self.charts, self.page, self.page
        )
    }
}

/// A glTF metallic-roughness material with the supported extensions, factors already
/// combined (textures multiply them at shading time).
#[derive(Clone, Debug)]
pub struct Material {
    pub name: String,
    /// Linear base colour and alpha (`baseColorFactor`).
    pub base_color: Vec4,
    pub base_color_texture: Option<TextureRef>,
    pub metallic: f32,
    pub roughness: f32,
    /// Roughness in G, metalness in B (glTF convention).
    pub metallic_roughness_texture: Option<TextureRef>,
    pub normal_texture: Option<TextureRef>,
    pub normal_scale: f32,
    /// Emitted radiance: `emissiveFactor × KHR_materials_emissive_strength`.
    pub emissive: Vec3,
    pub emissive_texture: Option<TextureRef>,
    /// `KHR_materials_ior` (default 1.5).
    pub ior: f32,
    /// `KHR_materials_specular`: `specularFactor` (default 1) and `specularColorFactor`
    /// (default 1,1,1); textures: specular in A, colour in RGB (sRGB).
    pub specular: f32,
    pub specular_texture: Option<TextureRef>,
    pub specular_color: Vec3,
    pub specular_color_texture: Option<TextureRef>,
    /// `KHR_materials_transmission` factor (default 0) and texture (R).
    pub transmission: f32,
    pub transmission_texture: Option<TextureRef>,
    pub double_sided: bool,
    /// glTF `alphaMode` (with `alphaCutoff`): how the base colour's alpha (factor × texture)
    /// covers the surface for rays.
    pub alpha_mode: AlphaMode,
}

/// glTF `alphaMode`: the surface's coverage by its base-colour alpha α (factor × texture).
///
/// The tracer's hit and shadow rays test it ([`crate::trace::tracer::Tracer`]): `Mask` covers
/// where α ≥ the cutoff and is a hole elsewhere; `Blend` is stochastic coverage, each ray
/// accepting the hit with probability α from a hash of the ray and the triangle (deterministic,
/// and on average the surface transmits 1 − α of the light straight through, unrefracted).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum AlphaMode {
    /// α is ignored: the surface covers everywhere (the glTF default).
    #[default]
    Opaque,
    /// Covered where α ≥ `alphaCutoff` (default 0.5), a hole elsewhere.
    Mask(f32),
    /// Covered with probability α (stochastic coverage).
    Blend,
}

impl Default for Material {
    /// The glTF default material: white, metallic 1, roughness 1 (the spec's defaults).
    fn default() -> Self {
        Self {
            name: "default".into(),
            base_color: Vec4::ONE,
            base_color_texture: None,
            metallic: 1.0,
            roughness: 1.0,
            metallic_roughness_texture: None,
            normal_texture: None,
            normal_scale: 1.0,
            emissive: Vec3::ZERO,
            emissive_texture: None,
            ior: 1.5,
            specular: 1.0,
            specular_texture: None,
            specular_color: Vec3::ONE,
            specular_color_texture: None,
            transmission: 0.0,
            transmission_texture: None,
            double_sided: false,
            alpha_mode: AlphaMode::Opaque,
        }
    }
}

impl Material {
    /// Every texture slot, in a fixed order (the content hash depends on it).
    pub fn textures(&self) -> [&Option<TextureRef>; 7] {
        [
            &self.base_color_texture,
            &self.metallic_roughness_texture,
            &self.normal_texture,
            &self.emissive_texture,
            &self.specular_texture,
            &self.specular_color_texture,
            &self.transmission_texture,
        ]
    }

    /// Whether the material emits light anywhere (a zero factor switches the texture off).
    pub fn is_emissive(&self) -> bool {
        self.emissive.max_element() > 0.0
    }
}

/// A texture as a material uses it: which texture, which UV set, and the
/// `KHR_texture_transform` (identity when absent).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TextureRef {
    /// Index into [`Scene::textures`].
    pub texture: usize,
    /// 0 or 1 (`texCoord`, or the transform's override).
    pub texcoord: u32,
    /// UV → texture coordinates.
    pub transform: Affine2,
}

/// How texture coordinates outside [0, 1] wrap.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Wrap {
    Repeat,
    MirroredRepeat,
    ClampToEdge,
}

/// A decoded texture in linear RGBA (sRGB-decoded when a material uses it as colour: base
/// colour, emissive, specular colour). An image used both as colour and as data becomes two
/// textures.
#[derive(Clone, Debug)]
pub struct Texture {
    pub name: String,
    pub width: u32,
    pub height: u32,
    /// Row-major, top row first (glTF UV (0,0) is the top-left corner).
    pub texels: Vec<Vec4>,
    pub wrap: [Wrap; 2],
    /// Bilinear (`true`) or nearest filtering.
    pub linear: bool,
}

/// Kinds of punctual light (`KHR_lights_punctual`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LightKind {
    Point,
    /// Cone angles in radians from the axis (glTF defaults 0 and π/4).
    Spot {
        inner_cone: f32,
        outer_cone: f32,
    },
    Directional,
}

/// A punctual light in world space.
#[derive(Clone, Debug)]
pub struct Light {
    pub name: String,
    pub kind: LightKind,
    pub position: Vec3,
    /// Unit direction the light travels (the node's −Z); unused for point lights.
    pub direction: Vec3,
    /// `color × intensity`: W/sr for point and spot, W/m² for directional.
    pub intensity: Vec3,
    /// Distance beyond which the light has no effect (`None`: infinite).
    pub range: Option<f32>,
}

/// A perspective camera in world space, looking down its −Z.
#[derive(Clone, Debug)]
pub struct Camera {
    pub name: String,
    /// Camera → world, rigid (scale removed).
    pub world_from_camera: Mat4,
    /// Vertical field of view in radians.
    pub yfov: f32,
    /// Width / height, when the file gives it.
    pub aspect: Option<f32>,
    pub znear: f32,
    pub zfar: Option<f32>,
}
