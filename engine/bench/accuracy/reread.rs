//! `slfvk bench accuracy --report-only DIR`: `report.md` and the plots written again from
//! `DIR/results.csv` and `DIR/report-context.txt`, without measuring, so a reader can check a
//! committed table against its CSV.
//!
//! `results.csv` carries every figure in full ([`super::outputs::write_csv`]), so the report
//! written from it is the report of the run. `report-context.txt` carries what is not a row:
//! the scene, the base setting, the truth's line and noise floor, the frame backend, the
//! points left out, the grids' tile order, the run's time and budget, one `key<TAB>value` per
//! line. The image grids are not redrawn (the CSV holds no images).
//!
//! A damaged file is refused with its path, line and column.
#![forbid(unsafe_code)]

use super::measure::PointResult;
use super::outputs::{setting_fields, CSV_COLUMNS};
use super::report::{write_report, ReportContext};
use super::sweep::{Lookup, Setting, SWEEPS};
use crate::files::write_bytes_atomically;
use anyhow::{bail, Context, Result};
use std::path::Path;

/// The name of the context file beside `results.csv`.
pub const CONTEXT_FILE: &str = "report-context.txt";

/// The `&'static` name of a sweep: `base` or one of [`SWEEPS`].
fn sweep_name(name: &str) -> Option<&'static str> {
    ["base"]
        .iter()
        .chain(SWEEPS.iter())
        .find(|n| **n == name)
        .copied()
}

/// Writes `report.md` and the plots of `dir` again from its CSV and context; returns the
/// report's text.
pub fn report_only(dir: &Path) -> Result<String> {
    let (results, extrapolated) = read_csv(&dir.join("results.csv"))?;
    let ctx = read_context(&dir.join(CONTEXT_FILE))?;
    write_report(dir, &results, &extrapolated, &ctx)
}

/// A field of `path` at `line`, column `column` (from 0) of `results.csv`'s columns, parsed,
/// or an error naming all three.
fn field<T: std::str::FromStr>(path: &Path, line: usize, column: usize, text: &str) -> Result<T> {
    named_field(path, line, column, CSV_COLUMNS[column], text)
}

/// [`field`] for a column named `name`, at `column` (from 0) of its line.
fn named_field<T: std::str::FromStr>(
    path: &Path,
    line: usize,
    column: usize,
    name: &str,
    text: &str,
) -> Result<T> {
    text.parse().ok().with_context(|| {
        format!(
            "{}: line {line}, column {} ({name}): {text:?} is not a valid value",
            path.display(),
            column + 1,
        )
    })
}

/// The setting in `fields[first..first + 12]` (the columns `spp` to `denoise`).
fn parse_setting(path: &Path, line: usize, fields: &[&str], first: usize) -> Result<Setting> {
    let at = |i: usize| fields[first + i];
    let number =
        |i: usize| -> Result<u32> { named_field(path, line, first + i, CSV_COLUMNS[2 + i], at(i)) };
    let f16 = match at(7) {
        "f16" => true,
        "f32" => false,
        other => bail!(
            "{}: line {line}, column {} (precision): {other:?} is neither f16 nor f32",
            path.display(),
            first + 8
        ),
    };
    let lookup = match at(8) {
        "bilinear" => Lookup::Interpolated,
        "nearest" => Lookup::Nearest,
        other => bail!(
            "{}: line {line}, column {} (lookup): {other:?} is neither bilinear nor nearest",
            path.display(),
            first + 9
        ),
    };
    Ok(Setting {
        spp: number(0)?,
        s: number(1)?,
        xy: number(2)?,
        z: number(3)?,
        w: number(4)?,
        k: number(5)?,
        clusters: number(6)?,
        f16,
        lookup,
        diffuse_scale: number(9)?,
        adaptive_pct: number(10)?,
        denoise: named_field(path, line, first + 11, "denoise", at(11))?,
    })
}

/// One row of `results.csv` (line number `line`, from 1).
fn parse_row(path: &Path, line: usize, text: &str) -> Result<PointResult> {
    let fields: Vec<&str> = text.split(',').collect();
    if fields.len() != CSV_COLUMNS.len() {
        bail!(
            "{}: line {line} has {} columns, expected {}",
            path.display(),
            fields.len(),
            CSV_COLUMNS.len()
        );
    }
    let f = |c: usize| fields[c];
    let Some(sweep) = sweep_name(f(1)) else {
        bail!(
            "{}: line {line}, column 2 (sweep): {:?} is no sweep of the study",
            path.display(),
            f(1)
        );
    };
    let num = |c: usize| field::<f64>(path, line, c, f(c));
    Ok(PointResult {
        sweep,
        setting: parse_setting(path, line, &fields, 2)?,
        extrapolated: field(path, line, 14, f(14))?,
        bake_paths: field(path, line, 15, f(15))?,
        bake_seconds: num(16)?,
        bake_reused: field(path, line, 17, f(17))?,
        compress_seconds: num(18)?,
        frame_ms: num(19)?,
        frame_backend: f(20).to_string(),
        memory_bytes: field(path, line, 21, f(21))?,
        matrix_rel_rmse: num(22)?,
        image_rel_rmse: num(23)?,
        image_psnr_db: num(24)?,
        probe_rel_rmse: num(25)?,
        probe_psnr_db: num(26)?,
        image: Vec::new(),
    })
}

/// The measured rows and the extrapolated rows of the `results.csv` at `path`.
pub fn read_csv(path: &Path) -> Result<(Vec<PointResult>, Vec<PointResult>)> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut lines = text.lines();
    let header = lines.next().unwrap_or_default();
    if header != CSV_COLUMNS.join(",") {
        bail!(
            "{}: line 1 is not the header of a `bench accuracy` results.csv ({})",
            path.display(),
            CSV_COLUMNS.join(",")
        );
    }
    let (mut measured, mut extrapolated) = (Vec::new(), Vec::new());
    for (i, row) in lines.enumerate() {
        let r = parse_row(path, i + 2, row)?;
        if r.extrapolated {
            extrapolated.push(r);
        } else {
            measured.push(r);
        }
    }
    Ok((measured, extrapolated))
}

/// One line of the context file, without tabs or line breaks in its value.
fn clean(value: &str) -> String {
    value.replace(['\t', '\n', '\r'], " ")
}

/// Writes `ctx` to `path` (see the module docs).
pub fn write_context(path: &Path, ctx: &ReportContext) -> Result<()> {
    let mut text = String::new();
    let mut put = |key: &str, values: &[&str]| {
        let values: Vec<String> = values.iter().map(|v| clean(v)).collect();
        text.push_str(&format!("{key}\t{}\n", values.join("\t")));
    };
    put("scene", &[&ctx.scene]);
    put("base", &[&setting_fields(&ctx.base).join(",")]);
    put("truth_line", &[&ctx.truth_line]);
    put("frame_backend", &[&ctx.frame_backend]);
    put("cancelled", &[&ctx.cancelled.to_string()]);
    put("elapsed_seconds", &[&ctx.elapsed_seconds.to_string()]);
    let budget = ctx.budget_seconds.map_or("none".into(), |b| b.to_string());
    put("budget_seconds", &[&budget]);
    put("floor", &[&ctx.floor.to_string()]);
    for line in &ctx.dropped {
        put("left_out", &[line]);
    }
    for (file, tiles) in &ctx.grids {
        let mut values = vec![file.as_str()];
        values.extend(tiles.iter().map(String::as_str));
        put("grid", &values);
    }
    write_bytes_atomically(path, text.as_bytes())
}

/// The context written by [`write_context`] at `path`.
pub fn read_context(path: &Path) -> Result<ReportContext> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut ctx = ReportContext {
        scene: String::new(),
        base: Setting::draft(),
        truth_line: String::new(),
        frame_backend: String::new(),
        dropped: Vec::new(),
        cancelled: false,
        grids: Vec::new(),
        elapsed_seconds: f64::NAN,
        budget_seconds: None,
        floor: 0.0,
    };
    for (i, line) in text.lines().enumerate() {
        let n = i + 1;
        let Some((key, value)) = line.split_once('\t') else {
            bail!("{}: line {n} is not KEY<TAB>VALUE", path.display());
        };
        let number = |v: &str| -> Result<f64> {
            v.parse().with_context(|| {
                format!("{}: line {n} ({key}): {v:?} is no number", path.display())
            })
        };
        match key {
            "scene" => ctx.scene = value.into(),
            "base" => {
                let fields: Vec<&str> = value.split(',').collect();
                if fields.len() != 12 {
                    bail!(
                        "{}: line {n} (base): {value:?} is not a setting",
                        path.display()
                    );
                }
                ctx.base = parse_setting(path, n, &fields, 0)?;
            }
            "truth_line" => ctx.truth_line = value.into(),
            "frame_backend" => ctx.frame_backend = value.into(),
            "cancelled" => ctx.cancelled = value == "true",
            "elapsed_seconds" => ctx.elapsed_seconds = number(value)?,
            "budget_seconds" if value == "none" => ctx.budget_seconds = None,
            "budget_seconds" => ctx.budget_seconds = Some(number(value)?),
            "floor" => ctx.floor = number(value)?,
            "left_out" => ctx.dropped.push(value.into()),
            "grid" => {
                let mut parts = value.split('\t').map(String::from);
                let file = parts.next().unwrap_or_default();
                ctx.grids.push((file, parts.collect()));
            }
            other => bail!("{}: line {n}: unknown key {other:?}", path.display()),
        }
    }
    Ok(ctx)
}
