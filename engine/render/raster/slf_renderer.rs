//! The SLF renderer: the draws of a [`GpuScene`] with the seamless reconstruction of Eq. 2.7,
//! recorded into any rendering scope — slfvk's own ([`Renderer`](super::Renderer), which
//! tone-maps afterwards) or a host program's ([`HostPass`](crate::gpu::HostPass)). Both go
//! through [`SlfRenderer::draw`], so the viewer, `slfvk render --gpu` and an embedding host
//! record the same commands.
//!
//! Per frame nothing is allocated: each shape's descriptor set was written at upload, and the
//! camera, transform and term count travel as push constants inside the command buffer. Any
//! number of frames may therefore be in flight with no per-frame resource and no stall.
#![forbid(unsafe_code)]

use super::scene::{GpuScene, GpuShape, ShapeLook, VERTEX_FLOATS};
use super::view::{Mode, View};
use crate::gpu::{
    BindingKind, DepthCompare, Device, DrawTarget, Format, GraphicsPipeline, GraphicsPipelineDesc,
    VertexAttribute, VertexFormat, VertexLayout,
};
use crate::shader_constants::{RASTER_KIND_PLAIN, RASTER_KIND_SLF};
use crate::shaders::raster as shaders;
use anyhow::{bail, Context, Result};
use bytemuck::{Pod, Zeroable};
use glam::{Mat4, Vec3, Vec4};
use std::sync::Arc;

/// Bindings of the geometry pass: the five SLF maps, the raw bake, then the alpha test's
/// texture and parameters (`super::material`).
const SURFACE_BINDINGS: [BindingKind; 8] = [BindingKind::SampledImage; 8];

/// The vertex buffer's attributes (`surface.vert`): position, normal, lightmap UV, the
/// base-colour texture's coordinates.
const VERTEX_ATTRIBUTES: [VertexAttribute; 4] = [
    VertexAttribute {
        location: 0,
        format: VertexFormat::Float3,
        offset: 0,
    },
    VertexAttribute {
        location: 1,
        format: VertexFormat::Float3,
        offset: 12,
    },
    VertexAttribute {
        location: 2,
        format: VertexFormat::Float2,
        offset: 24,
    },
    VertexAttribute {
        location: 3,
        format: VertexFormat::Float2,
        offset: 32,
    },
];

const _: () = assert!(VERTEX_FLOATS * 4 == 40, "VERTEX_ATTRIBUTES end at byte 40");

/// The geometry pass's push constants (`shaders_glsl/raster/surface.glsl`).
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct SurfacePush {
    view_proj: [f32; 16],
    eye: [f32; 4],
    spatial_grid: [u32; 4],
    /// terms, mode (`Mode::code`), kind (`RASTER_KIND_*`) | direction map
    /// (`math::DirectionMap::id`) << 8, has raw data.
    params: [u32; 4],
    color: [f32; 4],
}
const _: () = assert!(std::mem::size_of::<SurfacePush>() == 128);

/// The attachments an [`SlfRenderer`] draws into: those of the rendering scope its draws
/// are recorded in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SlfRendererDesc {
    /// The one colour attachment's format. It receives linear radiance (alpha 1), not
    /// tone-mapped: a float format keeps HDR values for the host's own tone mapping; an sRGB
    /// format encodes in hardware; a UNORM format clamps linear values to [0, 1].
    pub color_format: Format,
    /// The depth attachment's format (`Depth32Float`), or `None` to draw without depth test.
    pub depth_format: Option<Format>,
    /// Samples per pixel of the attachments (1 without MSAA). Default 1.
    pub samples: u32,
    /// The depth test, matching the host's projection: `Greater` for reversed Z (what
    /// [`View::from_camera`] builds; slfvk's default), `Less` for the classic 0-near mapping.
    pub depth_compare: DepthCompare,
}

impl SlfRendererDesc {
    /// One sample per pixel, reversed-Z depth test.
    pub fn new(color_format: Format, depth_format: Option<Format>) -> Self {
        Self {
            color_format,
            depth_format,
            samples: 1,
            depth_compare: DepthCompare::Greater,
        }
    }

    /// The same with `samples` samples per pixel.
    pub fn samples(self, samples: u32) -> Self {
        Self { samples, ..self }
    }

    /// The same with another depth test.
    pub fn depth_compare(self, depth_compare: DepthCompare) -> Self {
        Self {
            depth_compare,
            ..self
        }
    }
}

/// What one [`SlfRenderer::draw`] call draws: the scene once, placed by `model`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DrawParams {
    /// World → Vulkan clip space (the host's projection × view; y down, depth 0..1).
    pub view_proj: Mat4,
    /// The camera position in world space (the reconstruction looks up the outgoing
    /// direction towards it).
    pub eye: Vec3,
    /// The scene's object → world transform (identity: where it was baked). The light field
    /// is attached to the object, so a rigid (rotation + translation, or uniform scale)
    /// transform moves it exactly; a shear or non-uniform scale distorts the directions.
    pub model: Mat4,
    /// PCA terms used, clamped to each shape's k (a runtime value: no pipeline change).
    pub terms: u32,
    /// What the draws show. Default [`Mode::Radiance`].
    pub mode: Mode,
}

impl DrawParams {
    /// From the host's world → camera `view` matrix and camera → clip `projection` (Vulkan
    /// conventions: y down, depth in 0..1), at the identity transform.
    pub fn new(view: Mat4, projection: Mat4, terms: u32) -> Self {
        Self {
            view_proj: projection * view,
            eye: view.inverse().transform_point3(Vec3::ZERO),
            model: Mat4::IDENTITY,
            terms,
            mode: Mode::Radiance,
        }
    }

    /// The draw parameters of slfvk's own [`View`].
    pub fn from_view(view: &View) -> Self {
        Self {
            view_proj: view.view_proj,
            eye: view.eye,
            model: Mat4::IDENTITY,
            terms: view.terms,
            mode: view.mode,
        }
    }

    /// The same, placed by the object → world transform `model`.
    pub fn with_model(self, model: Mat4) -> Self {
        Self { model, ..self }
    }

    /// The same in another mode.
    pub fn with_mode(self, mode: Mode) -> Self {
        Self { mode, ..self }
    }
}

/// The pipeline drawing a [`GpuScene`] into attachments of one [`SlfRendererDesc`].
///
/// Synchronisation contract of [`draw`](Self::draw):
/// - **reads** the scene's vertex buffers (vertex input) and its textures (fragment
///   shader, SHADER_READ_ONLY_OPTIMAL; [`GpuScene::upload`] left them there and waited, and
///   nothing writes them again);
/// - **writes** the scope's colour attachment (and tests/writes its depth attachment), which
///   must be in COLOR_ATTACHMENT_OPTIMAL / DEPTH_ATTACHMENT_OPTIMAL: the host's barriers
///   before and after its rendering scope cover them, as for its own draws;
/// - records **no barrier**, allocates nothing per frame, and changes the bound pipeline,
///   descriptor set 0, push constants, vertex buffer 0 (and, through a `HostPass`, viewport
///   and scissor): the host re-binds its own state after it.
pub struct SlfRenderer {
    desc: SlfRendererDesc,
    pipeline: GraphicsPipeline,
}

impl SlfRenderer {
    /// Creates the pipeline for `desc`'s attachments (dynamic rendering; no render pass).
    ///
    /// ```no_run
    /// # fn main() -> anyhow::Result<()> {
    /// use slfvk::embed::{Device, Format, SlfRenderer, SlfRendererDesc};
    /// let device = Device::open_default()?;
    /// let desc = SlfRendererDesc::new(Format::Rgba16Float, Some(Format::Depth32Float)).samples(4);
    /// let renderer = SlfRenderer::new(&device, &desc)?;
    /// # drop(renderer);
    /// # Ok(())
    /// # }
    /// ```
    pub fn new(device: &Arc<Device>, desc: &SlfRendererDesc) -> Result<Self> {
        if matches!(
            desc.color_format,
            Format::Depth32Float | Format::R32Uint | Format::R32Float
        ) {
            bail!(
                "the SLF renderer draws RGBA colour; {:?} is not a colour format it can write",
                desc.color_format
            );
        }
        if let Some(depth) = desc.depth_format {
            if depth != Format::Depth32Float {
                bail!("the SLF renderer's depth attachment must be Depth32Float, not {depth:?}");
            }
        }
        let pipeline = GraphicsPipeline::multisampled(
            device,
            &GraphicsPipelineDesc {
                vertex: &shaders::SURFACE_VERT,
                fragment: &shaders::SURFACE_FRAG,
                bindings: &SURFACE_BINDINGS,
                push_constant_bytes: std::mem::size_of::<SurfacePush>() as u32,
                vertex_layout: Some(VertexLayout {
                    stride: (VERTEX_FLOATS * 4) as u32,
                    attributes: &VERTEX_ATTRIBUTES,
                }),
                color_formats: &[desc.color_format],
                depth_format: desc.depth_format,
                depth_compare: desc.depth_compare,
            },
            desc.samples,
            "slf geometry",
        )
        .with_context(|| format!("the SLF renderer for {desc:?}"))?;
        Ok(Self {
            desc: *desc,
            pipeline,
        })
    }

    /// The attachments this renderer draws into.
    pub fn desc(&self) -> &SlfRendererDesc {
        &self.desc
    }

    /// Records one draw per shape of `scene` into `target`'s open rendering scope (a
    /// [`Recorder`](crate::gpu::Recorder) scope or a host's [`HostPass`](crate::gpu::HostPass)),
    /// with `params`' camera, transform, term count and mode. Call it once per object
    /// instance; see the type's docs for what it reads and writes.
    ///
    /// ```no_run
    /// # fn frame<'a>(
    /// #     renderer: &'a slfvk::embed::SlfRenderer,
    /// #     scene: &'a slfvk::embed::GpuScene,
    /// #     pass: &mut slfvk::embed::HostPass<'a>,
    /// # ) -> anyhow::Result<()> {
    /// use glam::{Mat4, Vec3};
    /// use slfvk::embed::DrawParams;
    /// // World → camera: the camera at (0, 1, 4) looking down −Z.
    /// let view = Mat4::from_translation(-Vec3::new(0.0, 1.0, 4.0));
    /// let projection = slfvk::embed::reversed_z_perspective(1.0, 16.0 / 9.0, 0.1, None);
    /// let params = DrawParams::new(view, projection, 4);
    /// renderer.draw(pass, scene, &params)?;
    /// renderer.draw(pass, scene, &params.with_model(Mat4::from_translation(Vec3::X * 3.0)))?;
    /// # Ok(())
    /// # }
    /// ```
    pub fn draw<'a, T: DrawTarget<'a>>(
        &'a self,
        target: &mut T,
        scene: &'a GpuScene,
        params: &DrawParams,
    ) -> Result<()> {
        let determinant = params.model.determinant();
        if !determinant.is_finite() || determinant.abs() < 1e-12 {
            bail!(
                "object transform {:?} is singular (determinant {determinant}): the eye cannot \
                 be brought into the scene's frame",
                params.model
            );
        }
        let object = ObjectView {
            clip_from_object: params.view_proj * params.model,
            eye_in_object: params.model.inverse().transform_point3(params.eye),
            terms: params.terms,
            mode: params.mode,
        };
        for shape in &scene.shapes {
            target
                .draw_set(
                    &self.pipeline,
                    &shape.set,
                    bytemuck::bytes_of(&surface_push(shape, &object)),
                    Some(&shape.vertices),
                    shape.vertex_count,
                )
                .with_context(|| format!("drawing shape {:?}", shape.name))?;
        }
        Ok(())
    }
}

/// The camera as one object sees it: its clip matrix and the eye in the frame the light
/// field was baked in.
struct ObjectView {
    clip_from_object: Mat4,
    eye_in_object: Vec3,
    terms: u32,
    mode: Mode,
}

fn surface_push(shape: &GpuShape, view: &ObjectView) -> SurfacePush {
    let mut push = SurfacePush {
        view_proj: view.clip_from_object.to_cols_array(),
        eye: Vec4::from((view.eye_in_object, 1.0)).to_array(),
        spatial_grid: [1; 4],
        params: [
            0,
            view.mode.code(),
            RASTER_KIND_SLF,
            u32::from(shape.raw.is_some()),
        ],
        color: [0.0; 4],
    };
    match &shape.look {
        ShapeLook::Slf(t) => {
            let info = t.layout_info;
            push.spatial_grid = [info.spatial[0], info.spatial[1], info.grid[0], info.grid[1]];
            push.params[2] = RASTER_KIND_SLF | info.map.id() << 8;
            push.params[0] = if info.mean_only {
                0
            } else {
                view.terms.min(info.terms)
            };
        }
        ShapeLook::Plain { color, emitted } => {
            push.params[2] = RASTER_KIND_PLAIN;
            push.color = Vec4::from((*color, if *emitted { 1.0 } else { 0.0 })).to_array();
        }
    }
    push
}
