//! The options every command that loads or plans a scene shares: `--env` and its sky flags
//! ([`EnvArgs`]), and the scene, quality, overrides, seed and caustics of a plan ([`PlanArgs`]).
//! Their own file so that every command's file can use them without using another command's.

use crate::bake::plan::{plan, BakePlan, CausticsChoice, Quality};
use crate::pipeline::{load_scene, EnvSpec, DEFAULT_SEED};
use crate::scene::Scene;
use crate::slf::settings::SettingsOverrides;
use anyhow::{bail, Result};
use clap::Args;
use std::path::{Path, PathBuf};

/// `--msaa`: the raster renderer's anti-aliasing, for every command that draws with it.
#[derive(Args, Clone, Copy, Debug)]
pub struct MsaaArgs {
    /// Samples per pixel of the GPU raster renderer (MSAA: 1, 2, 4 or 8), resolved before
    /// tone mapping; clamped to what the device supports for a colour + depth target, with a
    /// message. 1 turns anti-aliasing off.
    #[arg(long, default_value_t = DEFAULT_MSAA, value_parser = parse_msaa, value_name = "1|2|4|8")]
    pub msaa: u32,
}

/// `--msaa` when not given: 4× smooths edges to within a few percent of the CPU renderer's 8
/// jittered rays (tests/raster_render.rs) and every desktop GPU supports it.
pub const DEFAULT_MSAA: u32 = 4;

/// `1|2|4|8` → the sample count.
fn parse_msaa(text: &str) -> Result<u32, String> {
    match text.parse::<u32>() {
        Ok(n @ (1 | 2 | 4 | 8)) => Ok(n),
        _ => Err(format!("{text:?}: samples per pixel are 1, 2, 4 or 8")),
    }
}

/// `--env` and `--env-scale`: what lights a scene from far away; every command that takes a
/// scene has them.
#[derive(Args, Clone, Debug)]
pub struct EnvArgs {
    /// Environment seen by rays that leave the scene: `white` (uniform radiance 1), `sky`
    /// (the Preetham daylight sky, no solar disc) or an equirectangular `.exr`/`.hdr` map.
    /// Default: none, or `white` when the scene has no light of its own.
    #[arg(long, value_name = "white|sky|FILE.exr|FILE.hdr")]
    pub env: Option<String>,
    /// Multiplies the environment's radiance.
    #[arg(long, default_value_t = 1.0, requires = "env")]
    pub env_scale: f32,
    /// `--env sky`: the sun's elevation above the horizon in degrees (default 45).
    #[arg(long, value_name = "DEG")]
    pub sun_elevation: Option<f32>,
    /// `--env sky`: the sun's azimuth in degrees, 0 towards −Z, 90 towards +X (default 0).
    #[arg(long, value_name = "DEG")]
    pub sun_azimuth: Option<f32>,
    /// `--env sky`: atmospheric turbidity, 1.7 (clear) to 10 (hazy) (default 3).
    #[arg(long)]
    pub turbidity: Option<f32>,
}

impl EnvArgs {
    /// What `--env` asks for (`None`: not given).
    pub fn spec(&self) -> Result<Option<EnvSpec>> {
        let scale = self.env_scale;
        let sky_flags = [self.sun_elevation, self.sun_azimuth, self.turbidity];
        if self.env.as_deref() != Some("sky") && sky_flags.iter().any(Option::is_some) {
            bail!("--sun-elevation, --sun-azimuth and --turbidity apply to --env sky only");
        }
        Ok(match self.env.as_deref() {
            None => None,
            Some("white") => Some(EnvSpec::White { scale }),
            Some("sky") => {
                let elevation = self.sun_elevation.unwrap_or(45.0).to_radians();
                let azimuth = self.sun_azimuth.unwrap_or(0.0).to_radians();
                let sun = glam::Vec3::new(
                    elevation.cos() * azimuth.sin(),
                    elevation.sin(),
                    -elevation.cos() * azimuth.cos(),
                );
                Some(EnvSpec::Sky {
                    sun,
                    turbidity: self.turbidity.unwrap_or(3.0),
                    scale,
                })
            }
            Some(file) => {
                let path = PathBuf::from(file);
                let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
                if !ext.eq_ignore_ascii_case("exr") && !ext.eq_ignore_ascii_case("hdr") {
                    bail!("--env {file}: expected white, sky or an .exr/.hdr file");
                }
                Some(EnvSpec::Map { path, scale })
            }
        })
    }

    /// The scene at `path` (the built-in one when `None`) lit as these flags say.
    pub fn load(&self, path: Option<&Path>) -> Result<Scene> {
        load_scene(path, self.spec()?.as_ref())
    }
}

/// Options every planned command shares.
#[derive(Args, Clone, Debug)]
pub struct PlanArgs {
    /// glTF 2.0 scene (.gltf or .glb); the built-in scene when absent.
    pub scene: Option<PathBuf>,
    #[command(flatten)]
    pub env: EnvArgs,
    /// Quality preset.
    #[arg(long, value_enum, default_value = "preview")]
    pub quality: Quality,
    /// `--spp`, `--x` … `--clusters`: settings for every shape, over the planner's and
    /// `extras.slf`'s.
    #[command(flatten)]
    pub overrides: SettingsOverrides,
    /// Seed of every random number.
    #[arg(long, default_value_t = DEFAULT_SEED)]
    pub seed: u64,
    /// What the bake does about caustic paths (diffuse → glossy → light): `auto` is `both`
    /// where a glossy surface can send a light's energy to a diffuse one, `off` elsewhere;
    /// `regularize` shades glossy vertices after a diffuse one at roughness ≥ 0.6, `clamp`
    /// caps each sample's indirect light at 16 × its cell's trimmed mean, `both` does the
    /// first then the second. Biased (the walls of tests/data/scenes/cornell-metal.gltf lose
    /// ≈ 3%); the reference renderer never uses it.
    #[arg(
        long,
        default_value = "auto",
        value_name = "auto|off|clamp|regularize|both"
    )]
    pub caustics: CausticsChoice,
}

impl PlanArgs {
    /// The scene these options name, lit as `--env` says.
    pub(super) fn load(&self) -> Result<Scene> {
        self.env.load(self.scene.as_deref())
    }

    /// The plan of `scene` with these options.
    pub(super) fn plan(&self, scene: &Scene) -> Result<BakePlan> {
        let mut plan = plan(scene, self.quality, &self.overrides, self.seed)?;
        plan.set_caustics(self.caustics);
        Ok(plan)
    }
}
