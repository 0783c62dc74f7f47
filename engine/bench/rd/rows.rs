//! The rows of `results.csv`: one per bake × compression setting × glossy shape, and one for
//! the measured glossy shapes together (shape [`ALL_GLOSSY`]); first, per bake, the same rows
//! of the raw bake uncompressed (k = η = 0, [`RdRow::is_raw`]). Written and read here, so
//! `--report-only` builds `rd.md` and `rd.png` from exactly the figures the run measured:
//! numbers are written in Rust's shortest form that reads back to the same value, text fields
//! are quoted as RFC 4180 says when they hold a comma, a quote or a line break.
//!
//! A damaged file is refused with its path, line and column, never a panic.
#![forbid(unsafe_code)]

use crate::files::write_atomically;
use crate::slf::compressed::Precision;
use crate::slf::settings::ShapeSettings;
use anyhow::{bail, Context, Result};
use std::io::Write as _;
use std::path::Path;

/// The shape column of the row that pools every measured glossy shape.
pub const ALL_GLOSSY: &str = "(all glossy)";

/// The header of `results.csv`.
pub const CSV_COLUMNS: [&str; 23] = [
    "scene",
    "quality",
    "bake",
    "shape",
    "map",
    "x",
    "y",
    "z",
    "w",
    "s",
    "spp",
    "k_asked",
    "eta_asked",
    "k",
    "eta",
    "precision",
    "gpu_bytes",
    "fetches_per_pixel",
    "eq24_error",
    "matrix_rel_rmse",
    "pixels",
    "image_rel_rmse",
    "image_psnr_db",
];

/// A shape's bake grid and sampling.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ShapeGrid {
    pub x: u32,
    pub y: u32,
    pub z: u32,
    pub w: u32,
    pub s: u32,
    pub spp: u32,
}

impl ShapeGrid {
    /// The grid and sampling of `settings`.
    pub fn of(settings: &ShapeSettings) -> Self {
        let (g, s) = (settings.grid, settings.sampling);
        Self {
            x: g.x,
            y: g.y,
            z: g.z,
            w: g.w,
            s: s.s,
            spp: s.spp,
        }
    }
}

/// The bakes of `rows`, in order of first appearance.
pub fn bakes(rows: &[RdRow]) -> Vec<&str> {
    let mut bakes: Vec<&str> = Vec::new();
    for r in rows {
        if !bakes.contains(&r.bake.as_str()) {
            bakes.push(&r.bake);
        }
    }
    bakes
}

/// One measured point of one shape (or of [`ALL_GLOSSY`]).
#[derive(Clone, Debug, PartialEq)]
pub struct RdRow {
    pub scene: String,
    pub quality: String,
    /// `planner` (the planner's maps) or `latlong` (the seed's map forced).
    pub bake: String,
    /// The shape's name, or [`ALL_GLOSSY`].
    pub shape: String,
    /// The shape's direction map; for [`ALL_GLOSSY`] the maps of its shapes joined by `+`.
    pub map: String,
    /// `None` for [`ALL_GLOSSY`] (its shapes' grids are their rows').
    pub grid: Option<ShapeGrid>,
    /// k and η the ladder asked for (0 and 0: the raw bake, uncompressed).
    pub k_asked: u32,
    pub eta_asked: u32,
    /// k and η compression used (clamped to the matrix); `None` for [`ALL_GLOSSY`] when its
    /// shapes differ.
    pub k: Option<u32>,
    pub eta: Option<u32>,
    pub precision: Precision,
    /// Bytes of the shape's images on the GPU (summed for [`ALL_GLOSSY`]).
    pub gpu_bytes: u64,
    /// Texture fetches per pixel of the reconstruction (the most of its shapes for
    /// [`ALL_GLOSSY`]).
    pub fetches_per_pixel: u32,
    /// Seed Eq. 2.4 (Σ of squared errors) and the relative RMSE of the stored maps against the
    /// compression input (summed and pooled for [`ALL_GLOSSY`]).
    pub eq24_error: f64,
    pub matrix_rel_rmse: f64,
    /// Measured light-field pixels of the shape(s) in the image.
    pub pixels: usize,
    /// Relative RMSE of the looked-up image against the path-traced truth over those pixels,
    /// and PSNR of the tone-mapped image (NaN without pixels).
    pub image_rel_rmse: f64,
    pub image_psnr_db: f64,
}

impl RdRow {
    /// Whether this is the row of every measured glossy shape together.
    pub fn is_all_glossy(&self) -> bool {
        self.shape == ALL_GLOSSY
    }

    /// Whether this row is of the raw bake, uncompressed (no bytes, fetches or matrix error).
    pub fn is_raw(&self) -> bool {
        self.k_asked == 0
    }

    /// Megabytes (MiB) on the GPU.
    pub fn mib(&self) -> f64 {
        self.gpu_bytes as f64 / f64::from(1u32 << 20)
    }

    fn fields(&self) -> Vec<String> {
        let opt = |v: Option<u32>| v.map_or(String::new(), |v| v.to_string());
        let g = |f: fn(&ShapeGrid) -> u32| opt(self.grid.as_ref().map(f));
        vec![
            self.scene.clone(),
            self.quality.clone(),
            self.bake.clone(),
            self.shape.clone(),
            self.map.clone(),
            g(|g| g.x),
            g(|g| g.y),
            g(|g| g.z),
            g(|g| g.w),
            g(|g| g.s),
            g(|g| g.spp),
            self.k_asked.to_string(),
            self.eta_asked.to_string(),
            opt(self.k),
            opt(self.eta),
            self.precision.to_string(),
            self.gpu_bytes.to_string(),
            self.fetches_per_pixel.to_string(),
            self.eq24_error.to_string(),
            self.matrix_rel_rmse.to_string(),
            self.pixels.to_string(),
            self.image_rel_rmse.to_string(),
            self.image_psnr_db.to_string(),
        ]
    }
}

/// `field` as a CSV field: quoted (quotes doubled) when it holds a comma, a quote or a line
/// break.
fn quote(field: &str) -> String {
    if field.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", field.replace('"', "\"\""))
    } else {
        field.to_string()
    }
}

/// Writes `rows` to `path` (atomically).
pub fn write_csv(path: &Path, rows: &[RdRow]) -> Result<()> {
    write_atomically(path, |out| {
        writeln!(out, "{}", CSV_COLUMNS.join(","))?;
        for row in rows {
            let fields: Vec<String> = row.fields().iter().map(|f| quote(f)).collect();
            writeln!(out, "{}", fields.join(","))?;
        }
        Ok(())
    })
}

/// The records of CSV `text` (quoted fields may hold line breaks), each with the line it
/// starts on; an unterminated quote is an error naming that line.
fn records(path: &Path, text: &str) -> Result<Vec<(usize, Vec<String>)>> {
    let mut records = Vec::new();
    let (mut fields, mut field) = (Vec::new(), String::new());
    let (mut line, mut start, mut quoted) = (1, 1, false);
    let mut chars = text.chars().peekable();
    while let Some(c) = chars.next() {
        match (quoted, c) {
            (true, '"') if chars.peek() == Some(&'"') => {
                chars.next();
                field.push('"');
            }
            (true, '"') => quoted = false,
            (false, '"') if field.is_empty() => quoted = true,
            (false, ',') => fields.push(std::mem::take(&mut field)),
            (false, '\n') => {
                fields.push(std::mem::take(&mut field));
                records.push((start, std::mem::take(&mut fields)));
                line += 1;
                start = line;
            }
            (false, '\r') if chars.peek() == Some(&'\n') => {}
            (_, c) => {
                if c == '\n' {
                    line += 1;
                }
                field.push(c);
            }
        }
    }
    if quoted {
        bail!(
            "{}: line {start}: a quoted field is not closed",
            path.display()
        );
    }
    if !field.is_empty() || !fields.is_empty() {
        fields.push(field);
        records.push((start, fields));
    }
    Ok(records)
}

/// Field `column` of a record at `line` of `path`, parsed, or an error naming all of them.
fn parse<T: std::str::FromStr>(path: &Path, line: usize, column: usize, text: &str) -> Result<T> {
    text.parse().ok().with_context(|| {
        format!(
            "{}: line {line}, column {} ({}): {text:?} is not a valid value",
            path.display(),
            column + 1,
            CSV_COLUMNS[column]
        )
    })
}

/// [`parse`] of an optional number (empty: `None`).
fn parse_opt(path: &Path, line: usize, column: usize, text: &str) -> Result<Option<u32>> {
    if text.is_empty() {
        Ok(None)
    } else {
        parse(path, line, column, text).map(Some)
    }
}

/// The rows of `path` as [`write_csv`] wrote them.
pub fn read_csv(path: &Path) -> Result<Vec<RdRow>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut records = records(path, &text)?.into_iter();
    match records.next() {
        Some((_, header)) if header == CSV_COLUMNS => {}
        Some((_, header)) => bail!(
            "{}: line 1: the header {:?} is not bench rd's ({})",
            path.display(),
            header.join(","),
            CSV_COLUMNS.join(",")
        ),
        None => bail!("{}: empty (no header)", path.display()),
    }
    records
        .map(|(line, fields)| parse_row(path, line, &fields))
        .collect()
}

/// One record of [`read_csv`].
fn parse_row(path: &Path, line: usize, f: &[String]) -> Result<RdRow> {
    if f.len() != CSV_COLUMNS.len() {
        bail!(
            "{}: line {line}: {} fields where the header has {}",
            path.display(),
            f.len(),
            CSV_COLUMNS.len()
        );
    }
    let number = |c: usize| -> Result<u32> { parse(path, line, c, &f[c]) };
    let opt = |c: usize| parse_opt(path, line, c, &f[c]);
    let float = |c: usize| -> Result<f64> { parse(path, line, c, &f[c]) };
    let grid = match (opt(5)?, opt(6)?, opt(7)?, opt(8)?, opt(9)?, opt(10)?) {
        (Some(x), Some(y), Some(z), Some(w), Some(s), Some(spp)) => {
            Some(ShapeGrid { x, y, z, w, s, spp })
        }
        (None, None, None, None, None, None) => None,
        _ => bail!(
            "{}: line {line}, columns 6 to 11 (x to spp): all six or none",
            path.display()
        ),
    };
    let precision = match f[15].as_str() {
        "f32" => Precision::F32,
        "f16" => Precision::F16,
        other => bail!(
            "{}: line {line}, column 16 (precision): {other:?} is neither f32 nor f16",
            path.display()
        ),
    };
    Ok(RdRow {
        scene: f[0].clone(),
        quality: f[1].clone(),
        bake: f[2].clone(),
        shape: f[3].clone(),
        map: f[4].clone(),
        grid,
        k_asked: number(11)?,
        eta_asked: number(12)?,
        k: opt(13)?,
        eta: opt(14)?,
        precision,
        gpu_bytes: parse(path, line, 16, &f[16])?,
        fetches_per_pixel: number(17)?,
        eq24_error: float(18)?,
        matrix_rel_rmse: float(19)?,
        pixels: parse(path, line, 20, &f[20])?,
        image_rel_rmse: float(21)?,
        image_psnr_db: float(22)?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(shape: &str, grid: Option<ShapeGrid>) -> RdRow {
        RdRow {
            scene: "a \"quoted\", scene".into(),
            quality: "draft".into(),
            bake: "planner".into(),
            shape: shape.into(),
            map: "reflected".into(),
            grid,
            k_asked: 4,
            eta_asked: 16,
            k: Some(4),
            eta: None,
            precision: Precision::F16,
            gpu_bytes: 123_456,
            fetches_per_pixel: 44,
            eq24_error: 0.1 + 0.2,
            matrix_rel_rmse: 1.0 / 3.0,
            pixels: 17,
            image_rel_rmse: f64::NAN,
            image_psnr_db: f64::INFINITY,
        }
    }

    #[test]
    fn rows_read_back_as_written() {
        let dir = std::env::temp_dir().join(format!("slfvk-rd-rows-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("results.csv");
        let grid = ShapeGrid {
            x: 16,
            y: 16,
            z: 22,
            w: 22,
            s: 1,
            spp: 4,
        };
        let rows = vec![row("line\nbreak", Some(grid)), row(ALL_GLOSSY, None)];
        write_csv(&path, &rows).unwrap();
        let back = read_csv(&path).unwrap();
        assert_eq!(back.len(), 2);
        for (a, b) in rows.iter().zip(&back) {
            // NaN ≠ NaN: compare the written forms.
            assert_eq!(a.fields(), b.fields());
        }
        assert!(back[1].is_all_glossy());
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::write(&path, text.replace(",f16,", ",f8,")).unwrap();
        let error = read_csv(&path).unwrap_err().to_string();
        assert!(error.contains("column 16 (precision)"), "{error}");
        std::fs::write(&path, text.replace("123456", "12x")).unwrap();
        let error = read_csv(&path).unwrap_err().to_string();
        assert!(error.contains("(gpu_bytes): \"12x\""), "{error}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
