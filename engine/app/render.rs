//! `slfvk render`: an image of a scene, path-traced (`--reference`, the ground truth) or
//! ray-cast from its surface light field (`--slf` compressed, `--slfraw` the uncompressed
//! bake), to `.exr` (linear) or `.png` (tone-mapped); the image itself is
//! [`crate::pipeline::image::render_image`]'s.
//!
//! Every input is checked before the render starts (flags, output type, file type, scene), so
//! a mistake costs no render time. The report names the size, the time and the mean colour of
//! the linear image, a figure two renders of the same view can be compared by at a glance.
//!
//! Ctrl-C (the cancel flag) stops a CPU render before its next pixel (a GPU render is one
//! short offscreen frame and finishes it); either way nothing is written and the exit code
//! says "interrupted".

use super::args::{EnvArgs, MsaaArgs};
use crate::pipeline::image::{render_image, ImageRequest, Made};
use crate::pipeline::DEFAULT_SEED;
use crate::render::image_file::Image;
use crate::render::offline::FieldFormat;
use anyhow::{bail, Result};
use clap::Args;
use glam::Vec3;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// `slfvk render` arguments.
#[derive(Args, Clone, Debug)]
pub struct RenderArgs {
    /// glTF 2.0 scene; the built-in scene when absent.
    pub scene: Option<PathBuf>,
    #[command(flatten)]
    pub env: EnvArgs,
    /// Path-trace every pixel (the ground truth).
    #[arg(long, conflicts_with_all = ["slf", "slfraw"])]
    pub reference: bool,
    /// Ray-cast from a compressed `.slf` of the scene (shapes not in it are path-traced).
    #[arg(long, conflicts_with = "slfraw")]
    pub slf: Option<PathBuf>,
    /// Ray-cast from a raw bake `.slfraw` of the scene (the uncompressed reference).
    #[arg(long)]
    pub slfraw: Option<PathBuf>,
    /// PCA terms used from a `.slf` (each shape uses at most its own k; 0: the mean map
    /// alone); default all.
    #[arg(long)]
    pub terms: Option<u32>,
    /// Render the `.slf` with the GPU raster renderer offscreen instead of the CPU ray caster
    /// (shaded once per pixel, anti-aliased by --msaa).
    #[arg(long, requires = "slf")]
    pub gpu: bool,
    #[command(flatten)]
    pub msaa: MsaaArgs,
    /// Use a `.slf`/`.slfraw` baked from another scene, matching shapes by name.
    #[arg(long)]
    pub force: bool,
    /// Output image: .exr (linear) or .png (tone-mapped sRGB).
    #[arg(short, long)]
    pub output: PathBuf,
    #[arg(long, default_value_t = 512)]
    pub width: u32,
    #[arg(long, default_value_t = 512)]
    pub height: u32,
    /// Samples per pixel: paths with --reference (default 64), jittered primary rays from a
    /// light field (default 8).
    #[arg(long)]
    pub spp: Option<u32>,
    /// glTF camera index (default: the first camera, else one framing the scene).
    #[arg(long)]
    pub camera: Option<usize>,
    /// Exposure in stops for .png output.
    #[arg(long, default_value_t = 0.0)]
    pub exposure: f32,
    #[arg(long, default_value_t = DEFAULT_SEED)]
    pub seed: u64,
}

/// `slfvk render`: a path-traced (`--reference`) or light-field (`--slf`, `--slfraw`) image;
/// stops without writing it once `cancel` is set.
pub fn render_command(args: &RenderArgs, cancel: &AtomicBool) -> Result<String> {
    let field = match (&args.slf, &args.slfraw, args.reference) {
        (Some(path), _, _) => Some((path.as_path(), FieldFormat::Compressed)),
        (_, Some(path), _) => Some((path.as_path(), FieldFormat::Raw)),
        (None, None, true) => None,
        (None, None, false) => {
            bail!("render needs one of --reference, --slf FILE.slf, --slfraw FILE.slfraw")
        }
    };
    if field.is_none() && args.terms.is_some() {
        bail!("--terms applies to --slf renders only");
    }
    if args.gpu && args.spp.is_some() {
        bail!("--spp does not apply to --gpu: the raster renderer's samples are --msaa");
    }
    check_image_type(&args.output)?;
    if !args.exposure.is_finite() {
        bail!("--exposure {}: must be a finite number", args.exposure);
    }
    let scene = args.env.load(args.scene.as_deref())?;
    // The clock covers everything a render needs past the scene: the BVH, the light field's
    // reads, the pixels.
    let started = Instant::now();
    let rendered = field
        .map_or(Ok(()), |(path, format)| check_field_type(path, format))
        .and_then(|()| render_image(&scene, &request(args, field), cancel));
    if cancel.load(Ordering::SeqCst) {
        bail!("interrupted: {} was not written", args.output.display());
    }
    let rendered = rendered?;
    let seconds = started.elapsed().as_secs_f64();
    let image = &rendered.image;
    image.write(&args.output, args.exposure)?;
    let mean = mean_colour(image);
    Ok(format!(
        "{}×{} at {} spp {} in {seconds:.2} s, mean colour ({:.4}, {:.4}, {:.4}) → {}\n",
        image.width,
        image.height,
        rendered.spp,
        how(&rendered.made, scene.shapes.len()),
        mean.x,
        mean.y,
        mean.z,
        args.output.display()
    ))
}

/// The request `args` make, with the light field `field` (`None`: the path-traced reference).
fn request<'a>(args: &'a RenderArgs, field: Option<(&'a Path, FieldFormat)>) -> ImageRequest<'a> {
    ImageRequest {
        field,
        force: args.force,
        gpu: args.gpu,
        msaa: args.msaa.msaa,
        width: args.width,
        height: args.height,
        spp: args.spp,
        camera: args.camera,
        terms: args.terms,
        exposure: args.exposure,
        seed: args.seed,
    }
}

/// How the image was made, in words, for a scene of `shapes` shapes.
fn how(made: &Made, shapes: usize) -> String {
    match made {
        Made::PathTraced => "path-traced".to_string(),
        Made::CpuField {
            path,
            covered,
            terms,
            field_fraction,
        } => format!(
            "from {} ({covered} of {shapes} shapes{}; {:.1}% of the samples from the light \
             field, the rest path-traced)",
            path.display(),
            terms.map_or(String::new(), |t| format!(", {t} terms")),
            100.0 * field_fraction
        ),
        Made::GpuField {
            path,
            device,
            covered,
            terms,
            samples,
        } => format!(
            "from {} on {device} at {samples}× MSAA ({covered} of {shapes} shapes, {terms} \
             terms; the rest drawn with the fallback: emission, or base colour lit by the \
             environment)",
            path.display()
        ),
    }
}

/// The average linear RGB of an image's pixels.
fn mean_colour(image: &Image) -> Vec3 {
    let sum = image.pixels.iter().fold([0f64; 3], |acc, p| {
        std::array::from_fn(|c| acc[c] + f64::from(p[c]))
    });
    let n = image.pixels.len().max(1) as f64;
    Vec3::from_array(sum.map(|s| (s / n) as f32))
}

/// Refuses an output path that is neither `.exr` nor `.png` before any work is done.
fn check_image_type(path: &Path) -> Result<()> {
    match lowercase_extension(path).as_deref() {
        Some("exr" | "png") => Ok(()),
        _ => bail!("{}: unknown image type (use .exr or .png)", path.display()),
    }
}

/// Refuses a light-field path whose extension names the other format (`--slf x.slfraw`),
/// with the flag that would read it; other names are left to the file's own magic number.
fn check_field_type(path: &Path, format: FieldFormat) -> Result<()> {
    let other = match format {
        FieldFormat::Compressed => FieldFormat::Raw,
        FieldFormat::Raw => FieldFormat::Compressed,
    };
    if lowercase_extension(path).as_deref() == Some(other.extension()) {
        bail!(
            "{}: a .{} file given to --{}; use --{} for it",
            path.display(),
            other.extension(),
            format.extension(),
            other.extension()
        );
    }
    Ok(())
}

fn lowercase_extension(path: &Path) -> Option<String> {
    path.extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
}
