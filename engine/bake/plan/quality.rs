//! The quality presets (`--quality draft|preview|final|paper`) and what each sets before the
//! planner's per-shape rules and the overrides apply.
#![forbid(unsafe_code)]

/// Quality presets. `Paper` is the seed's Table 3.1 (X×Y 256², glossy Z×W 64×32 on the seed's
/// lat-long map, k 8, η 256, s 5), except that view-independent shapes bake one direction,
/// where the seed used 32×16;
/// like the seed, it gives every shape X×Y 256². The other presets share a scene-wide texel
/// budget (draft 2¹⁴, preview 2¹⁶, final 2¹⁷ texels) by area (the planner's density rule).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quality {
    Draft,
    Preview,
    Final,
    Paper,
}

impl Quality {
    /// The preset's name, as `--quality` spells it.
    pub fn name(self) -> &'static str {
        match self {
            Quality::Draft => "draft",
            Quality::Preview => "preview",
            Quality::Final => "final",
            Quality::Paper => "paper",
        }
    }

    /// What the preset sets.
    pub(super) fn settings(self) -> Preset {
        match self {
            Quality::Draft => Preset {
                xy: 32,
                texel_budget: Some(1 << 14),
                max_w: 8,
                s: 1,
                k: 4,
                clusters: 16,
                spp: 4,
                diffuse_spp: 16,
                choose_maps: true,
            },
            Quality::Preview => Preset {
                xy: 64,
                texel_budget: Some(1 << 16),
                max_w: 16,
                s: 3,
                k: 6,
                clusters: 64,
                spp: 4,
                diffuse_spp: 64,
                choose_maps: true,
            },
            Quality::Final => Preset {
                xy: 128,
                texel_budget: Some(1 << 17),
                max_w: 32,
                s: 5,
                k: 8,
                clusters: 128,
                spp: 8,
                diffuse_spp: 256,
                choose_maps: true,
            },
            Quality::Paper => Preset {
                xy: 256,
                texel_budget: None,
                max_w: 32,
                s: 5,
                k: 8,
                clusters: 256,
                spp: 4,
                diffuse_spp: 256,
                choose_maps: false,
            },
        }
    }
}

/// What a preset sets.
#[derive(Clone, Copy, Debug)]
pub(super) struct Preset {
    /// Spatial resolution X = Y where density does not decide it (the paper preset, a scene
    /// without area); the texture rule's cap is 4× this.
    pub xy: u32,
    /// The scene-wide texel budget Σ X·Y that the density rule shares out by area
    /// (`density`); `None` for a fixed X = Y = `xy` on every shape.
    pub texel_budget: Option<u64>,
    /// Largest W for glossy shapes (Z = 2W).
    pub max_w: u32,
    /// Super-sampling of glossy shapes.
    pub s: u32,
    /// PCA terms of glossy shapes.
    pub k: u32,
    /// Clusters of glossy shapes.
    pub clusters: u32,
    /// Samples per sub-direction of a glossy shape.
    pub spp: u32,
    /// Samples per point of a view-independent shape.
    pub diffuse_spp: u32,
    /// Whether the planner chooses each shape's direction map (`directions`); the paper preset
    /// keeps the seed's lat-long map.
    pub choose_maps: bool,
}
