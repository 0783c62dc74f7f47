//! `slfvk compress` and `slfvk info`: the arguments, one call into [`crate::pipeline`] each,
//! and the words.

use super::args::EnvArgs;
use super::denoise::{DenoiseFlags, DenoiseSwitch};
use crate::bake::adaptive::AdaptiveSummary;
use crate::bake::record::{read_record, BakeRecord, ShapeRecord};
use crate::cpca::CpcaParams;
use crate::math::DirectionMap;
use crate::pipeline::inspect::{inspect, FileInfo, RawFileInfo};
use crate::pipeline::{
    choose_backend, compress_file, BackendRequest, CompressOptions, Denoise, ShapeSummary,
    TermsOverride,
};
use crate::slf::compressed::{CompressedShapeInfo, Precision, ShapeFigures, SlfHeader};
use crate::slf::raw::RawReader;
use anyhow::{bail, Result};
use clap::Args;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

/// `slfvk compress` arguments.
#[derive(Args, Clone, Debug)]
pub struct CompressArgs {
    /// The raw bake (`.slfraw`).
    pub input: PathBuf,
    /// Output `.slf`.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Where the compression runs: `auto` is Vulkan compute on a GPU and the CPU backend on a
    /// CPU device such as lavapipe (it prints which and why).
    #[arg(long, value_enum, default_value = "auto")]
    pub backend: BackendRequest,
    /// PCA terms k (overrides the plan carried in the bake).
    #[arg(long)]
    pub terms: Option<u32>,
    /// Clusters η (overrides the plan).
    #[arg(long)]
    pub clusters: Option<u32>,
    /// Apply --terms/--clusters to this shape only.
    #[arg(long)]
    pub shape: Option<String>,
    /// Map storage (the f16 error is measured and reported either way).
    #[arg(long, value_enum, default_value = "f32")]
    pub precision: Precision,
    /// Seed of the k-means++ initialisation.
    #[arg(long, default_value_t = CpcaParams::new(1, 1).seed)]
    pub seed: u64,
    /// Denoise each shape before compressing it (texture space, per direction cell, never
    /// across UV charts); needs the scene it was baked from (--scene; the built-in scene when
    /// absent). The .slf's settings hash then differs from the bake's.
    #[arg(long, value_enum, default_value = "off")]
    pub denoise: DenoiseSwitch,
    /// The glTF scene the bake was made from, which --denoise on and shapes on the reflected
    /// direction map (their cells below each texel's surface are filled from its geometry)
    /// need; the built-in scene when absent.
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Record no stage times in the file, so that compressing one bake twice with the same
    /// options on the same device writes the same bytes (on either backend).
    #[arg(long)]
    pub reproducible: bool,
    #[command(flatten)]
    pub env: EnvArgs,
    #[command(flatten)]
    pub denoise_flags: DenoiseFlags,
}

/// `slfvk compress`: every shape of a bake, with its figures ([`compress_file`]); stops before
/// the next shape once `cancel` is set (Ctrl-C), without writing the output.
pub fn compress_command(args: &CompressArgs, cancel: &AtomicBool) -> Result<String> {
    for (flag, value) in [("--terms", args.terms), ("--clusters", args.clusters)] {
        if value == Some(0) {
            bail!("{flag} 0: compression needs at least one");
        }
    }
    let choice = choose_backend(args.backend)?;
    eprintln!("{}", choice.line("compress"));
    let on_reflected_map = RawReader::open(&args.input)?
        .header()
        .shapes
        .iter()
        .any(|s| s.settings.grid.map == DirectionMap::Reflected && s.columns() > 1);
    let needs_scene = args.denoise == DenoiseSwitch::On || on_reflected_map;
    let scene = if needs_scene || args.scene.is_some() {
        Some(Arc::new(args.env.load(args.scene.as_deref())?))
    } else {
        None
    };
    let denoise = match (args.denoise, &scene) {
        (DenoiseSwitch::On, Some(scene)) => Some(Denoise {
            scene: scene.clone(),
            params: args.denoise_flags.params(),
        }),
        _ => None,
    };
    let options = CompressOptions {
        denoise,
        scene,
        precision: args.precision,
        seed: args.seed,
        stage_times: !args.reproducible,
        overrides: vec![TermsOverride {
            shape: args.shape.clone(),
            terms: args.terms,
            clusters: args.clusters,
        }],
        ..choice.options()
    };
    let report = compress_file(&args.input, &args.output, &options, cancel)?;
    Ok(report.to_string())
}

/// `slfvk info` arguments.
#[derive(Args, Clone, Debug)]
pub struct InfoArgs {
    /// A `.slfraw` or `.slf` file.
    pub file: PathBuf,
}

/// `slfvk info`: the contents of a `.slfraw` or `.slf` file.
pub fn info_command(args: &InfoArgs) -> Result<String> {
    let mut out = String::new();
    match inspect(&args.file)? {
        FileInfo::Raw(raw) => describe_raw(&mut out, &args.file, &raw)?,
        FileInfo::Compressed { header, shapes } => {
            describe_compressed(&mut out, &args.file, &header, &shapes)?
        }
    }
    Ok(out)
}

/// A raw bake or shard: its header, then one line per shape.
fn describe_raw(out: &mut String, path: &Path, raw: &RawFileInfo) -> Result<()> {
    let h = &raw.header;
    let kind = match &raw.part {
        Some(part) => format!("{part} of a raw bake"),
        None => "raw bake".to_string(),
    };
    writeln!(
        out,
        "{}: {kind}, quality {}, scene {:016x}, settings {:016x}, seed {}",
        path.display(),
        h.quality,
        h.scene_hash,
        h.settings_hash,
        h.seed
    )?;
    // The record beside the file, when it is this bake's (a stale one is left unsaid).
    let record = read_record(path)?;
    let record = record.as_ref().filter(|r| r.matches(h));
    if let Some(a) = &h.adaptive {
        writeln!(
            out,
            "adaptive (format version {}): target error {:.2}%, floor {}, {}..={} batches of \
             at least {} paths",
            h.version(),
            100.0 * a.target,
            a.floor,
            a.min_batches,
            a.max_batches,
            a.min_batch_paths
        )?;
    }
    for (index, (s, &rows)) in h.shapes.iter().zip(&raw.stored_rows).enumerate() {
        let held = match raw.part {
            Some(_) => format!(", {rows} of its {} rows here", s.rows()),
            None => String::new(),
        };
        writeln!(
            out,
            "  {:<32} {}, s={}, spp={}, plan k={} η={}, {:.1} MiB{held}",
            s.name,
            s.settings.grid,
            s.settings.sampling.s,
            s.settings.sampling.spp,
            s.settings.compression.k,
            s.settings.compression.clusters,
            (rows * s.row_floats() * 4) as f64 / (1 << 20) as f64
        )?;
        let predicted = record.and_then(|r| r.shapes.iter().find(|p| p.name == s.name));
        out.extend(predicted.map(predicted_line));
        if let Some(stats) = raw.stats.get(index) {
            writeln!(out, "    {}", stats_line(stats))?;
        }
    }
    if !raw.stats.is_empty() {
        let mut all = AdaptiveSummary::default();
        raw.stats.iter().for_each(|stats| all.merge(stats));
        writeln!(out, "  all shapes: {}", stats_line(&all))?;
    }
    if let Some(r) = record {
        describe_record(out, r)?;
    }
    Ok(())
}

/// A shape's line of the bake record: what its pilot predicted.
fn predicted_line(p: &ShapeRecord) -> String {
    format!(
        "    predicted {:.1} s, error per cell median {:.2}%, 95th percentile {:.2}%\n",
        p.seconds,
        100.0 * p.error_median,
        100.0 * p.error_p95
    )
}

/// The bake record's totals: predicted against achieved.
fn describe_record(out: &mut String, r: &BakeRecord) -> Result<()> {
    let budget = match r.budget_seconds {
        Some(b) => format!("budget {b:.0} s, "),
        None => String::new(),
    };
    let resumed = if r.rows_resumed > 0 {
        format!(" (this run only: {} rows were resumed)", r.rows_resumed)
    } else {
        String::new()
    };
    writeln!(
        out,
        "record: {budget}pilot {:.2} s; predicted {:.1} s, {:.3} M paths, RMS error over texels \
         {:.2}%, raw {:.2} MiB, compressed {:.2} MiB; achieved {:.1} s ({:.2}× the prediction), \
         {:.3} M paths{resumed}",
        r.pilot_seconds,
        r.predicted_seconds,
        r.predicted_paths * 1e-6,
        100.0 * r.predicted_rms_error,
        r.predicted_raw_bytes as f64 / f64::from(1 << 20),
        r.predicted_compressed_bytes as f64 / f64::from(1 << 20),
        r.achieved_seconds,
        r.achieved_seconds / r.predicted_seconds.max(1e-9),
        r.achieved_paths as f64 * 1e-6
    )?;
    Ok(())
}

/// One shape's stored cell statistics: `slfvk bake`'s adaptive line, without the paths.
fn stats_line(stats: &AdaptiveSummary) -> String {
    format!(
        "{} cells sampled, batches mean {:.1}, max {}, {}",
        stats.cells,
        stats.mean_batches(),
        stats.max_batches,
        stats.capped_and_errors()
    )
}

/// A compressed file: its header, then each shape as `slfvk compress` printed it.
fn describe_compressed(
    out: &mut String,
    path: &Path,
    header: &SlfHeader,
    shapes: &[(CompressedShapeInfo, ShapeFigures)],
) -> Result<()> {
    writeln!(
        out,
        "{}: compressed, {:?}, scene {:016x}, settings {:016x}",
        path.display(),
        header.precision,
        header.scene_hash,
        header.settings_hash
    )?;
    for (info, figures) in shapes {
        write!(out, "{}", ShapeSummary { info, figures })?;
    }
    Ok(())
}
