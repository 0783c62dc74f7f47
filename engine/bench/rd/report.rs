//! `rd.md`: what the rows of `results.csv` say, as pure functions of the rows (so
//! `--report-only` writes the same bytes from the CSV):
//!
//! - the bakes' grids per shape (the planner trades X×Y for Z×W on its maps at about the
//!   same number of cells);
//! - per bake, the Pareto front of the glossy shapes together over (bytes on the GPU, image
//!   error), both precisions in one front;
//! - the comparison issue 17 asks for: at equal fetches per pixel (the same k) and equal
//!   bytes, how much lower the planner's maps' image error is than the lat-long map's. Per k
//!   and precision each bake's points over η form a curve of image error against bytes; each
//!   curve is interpolated (linearly in log bytes and log error) at the other curve's points
//!   that lie within its own range of bytes, never extrapolated, and the ratios planner /
//!   lat-long at all those points are summarised by their geometric mean ("lower by" is one
//!   minus it), their least and their greatest.
#![forbid(unsafe_code)]

use super::rows::{bakes, RdRow, ALL_GLOSSY};
use crate::bench::accuracy::ranking::{pareto_front, Tradeoff};
use crate::slf::compressed::Precision;
use std::fmt::Write as _;

/// The bake whose maps are compared against [`REFERENCE`].
pub const CANDIDATE: &str = "planner";
/// The seed's lat-long map.
pub const REFERENCE: &str = "latlong";

/// A curve's points (bytes, error), sorted by bytes, at most one per byte count (the first),
/// and only finite positive ones (a log needs them).
fn curve(points: impl Iterator<Item = (f64, f64)>) -> Vec<(f64, f64)> {
    let mut points: Vec<(f64, f64)> = points
        .filter(|(b, e)| b.is_finite() && *b > 0.0 && e.is_finite() && *e > 0.0)
        .collect();
    points.sort_by(|a, b| a.0.total_cmp(&b.0));
    points.dedup_by(|later, earlier| later.0 == earlier.0);
    points
}

/// The error of `curve` (sorted by bytes) at `bytes`, linear in log bytes and log error
/// between the two points around it; `None` outside the curve's range of bytes.
pub fn interpolate_log(curve: &[(f64, f64)], bytes: f64) -> Option<f64> {
    let (first, last) = (curve.first()?, curve.last()?);
    if !(first.0..=last.0).contains(&bytes) {
        return None;
    }
    let upper = curve.partition_point(|p| p.0 < bytes).min(curve.len() - 1);
    let (b1, e1) = curve[upper];
    if b1 == bytes || upper == 0 {
        return Some(e1);
    }
    let (b0, e0) = curve[upper - 1];
    let t = (bytes.ln() - b0.ln()) / (b1.ln() - b0.ln());
    Some((e0.ln() + t * (e1.ln() - e0.ln())).exp())
}

/// The ratios candidate / reference of two curves at equal bytes: at each point of either
/// that the other's range covers.
pub fn ratios_at_equal_bytes(candidate: &[(f64, f64)], reference: &[(f64, f64)]) -> Vec<f64> {
    let at_candidate = candidate
        .iter()
        .filter_map(|&(b, e)| Some(e / interpolate_log(reference, b)?));
    let at_reference = reference
        .iter()
        .filter_map(|&(b, e)| Some(interpolate_log(candidate, b)? / e));
    at_candidate.chain(at_reference).collect()
}

/// One line of the comparison: a k (and so the fetches per pixel) at one precision.
#[derive(Clone, Debug, PartialEq)]
pub struct Comparison {
    pub k: u32,
    pub fetches_per_pixel: u32,
    pub precision: Precision,
    /// The ratios candidate / reference at equal bytes.
    pub ratios: Vec<f64>,
    /// Each curve's range of MiB, (candidate, reference).
    pub mib: [(f64, f64); 2],
}

impl Comparison {
    /// The geometric mean of the ratios (`None` without any: the curves share no bytes).
    pub fn mean_ratio(&self) -> Option<f64> {
        geometric_mean(&self.ratios)
    }
}

fn geometric_mean(values: &[f64]) -> Option<f64> {
    (!values.is_empty())
        .then(|| (values.iter().map(|r| r.ln()).sum::<f64>() / values.len() as f64).exp())
}

/// The rows of `shape` of `bake` at `precision` and asked k.
fn curve_rows<'a>(
    rows: &'a [RdRow],
    bake: &'a str,
    shape: &'a str,
    precision: Precision,
    k: u32,
) -> impl Iterator<Item = &'a RdRow> + 'a {
    rows.iter().filter(move |r| {
        r.bake == bake && r.shape == shape && r.precision == precision && r.k_asked == k
    })
}

/// The comparisons of `shape` (a shape's name or [`ALL_GLOSSY`]), per asked k (ascending)
/// and precision (f32 first).
pub fn comparisons(rows: &[RdRow], shape: &str) -> Vec<Comparison> {
    let mut ks: Vec<u32> = (rows.iter().filter(|r| !r.is_raw()))
        .map(|r| r.k_asked)
        .collect();
    ks.sort_unstable();
    ks.dedup();
    let mut out = Vec::new();
    for k in ks {
        for precision in [Precision::F32, Precision::F16] {
            let of = |bake| {
                curve(
                    curve_rows(rows, bake, shape, precision, k)
                        .map(|r| (r.mib(), r.image_rel_rmse)),
                )
            };
            let (candidate, reference) = (of(CANDIDATE), of(REFERENCE));
            if candidate.is_empty() || reference.is_empty() {
                continue;
            }
            let range = |c: &[(f64, f64)]| (c[0].0, c[c.len() - 1].0);
            let fetches = curve_rows(rows, CANDIDATE, shape, precision, k)
                .chain(curve_rows(rows, REFERENCE, shape, precision, k))
                .map(|r| r.fetches_per_pixel)
                .max()
                .unwrap_or(0);
            out.push(Comparison {
                k,
                fetches_per_pixel: fetches,
                precision,
                ratios: ratios_at_equal_bytes(&candidate, &reference),
                mib: [range(&candidate), range(&reference)],
            });
        }
    }
    out
}

/// The indices into `rows` of the Pareto front of `bake`'s [`ALL_GLOSSY`] rows over (bytes,
/// image error), by bytes.
pub fn front(rows: &[RdRow], bake: &str) -> Vec<usize> {
    let picked: Vec<usize> = (0..rows.len())
        .filter(|&i| rows[i].bake == bake && rows[i].is_all_glossy() && !rows[i].is_raw())
        .collect();
    // `Tradeoff` names its cost seconds; here the cost is bytes.
    let points: Vec<Tradeoff> = picked
        .iter()
        .map(|&i| Tradeoff {
            seconds: rows[i].gpu_bytes as f64,
            error: rows[i].image_rel_rmse,
        })
        .collect();
    pareto_front(&points)
        .into_iter()
        .map(|j| picked[j])
        .collect()
}

/// A figure with 4 significant digits, in powers of ten below 0.001 (`—` when not finite).
fn sig(v: f64) -> String {
    if !v.is_finite() {
        return "—".into();
    }
    if v == 0.0 {
        return "0".into();
    }
    if v.abs() < 1e-3 {
        return format!("{v:.3e}");
    }
    let digits = (3 - v.abs().log10().floor() as i32).max(0) as usize;
    format!("{v:.digits$}")
}

/// `rd.md` of `rows` (module docs).
pub fn markdown(rows: &[RdRow]) -> String {
    let mut md = String::new();
    let first = rows.first();
    let scene = first.map_or("", |r| r.scene.as_str());
    let quality = first.map_or("", |r| r.quality.as_str());
    let _ = writeln!(md, "# Rate–distortion: direction maps and precision\n");
    let _ = writeln!(
        md,
        "Scene {scene:?}, quality {quality}, {} rows of `results.csv`. Bytes: the images the \
         raster renderer holds for the measured glossy shapes (`ShapeLayout`: surface map, view \
         atlas with gutters and unused tiles, mean, ids, tile corners) at RGBA32F/RGBA16F and \
         R32UI. Fetches per pixel: 4·(3 + 2k). Image error: relative RMSE of the linear \
         radiance over those shapes' light-field pixels, looked up in the compressed file as \
         the renderers do, against the path-traced truth. Eq. 2.4 and the matrix error are \
         against the compression input.\n",
        rows.len()
    );
    write_grids(&mut md, rows);
    for bake in bakes(rows) {
        write_front(&mut md, rows, bake);
    }
    write_comparisons(&mut md, rows);
    md
}

/// Each bake's shapes: grid, measured pixels and the raw bake's image error (its rows with
/// k = η = 0).
fn write_grids(md: &mut String, rows: &[RdRow]) {
    let _ = writeln!(
        md,
        "## Bakes\n\nThe raw bake looked up uncompressed (as `bench chain` does): the error its \
         grid and noise leave before compression, the floor of its curve.\n"
    );
    let _ = writeln!(
        md,
        "| bake | shape | map | X×Y | Z×W | s | spp | pixels | raw bake image rel. RMSE |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|");
    for r in rows.iter().filter(|r| r.is_raw()) {
        let grid = r.grid.map_or(
            ["—".to_string(), "—".into(), "—".into(), "—".into()],
            |g| {
                [
                    format!("{}×{}", g.x, g.y),
                    format!("{}×{}", g.z, g.w),
                    g.s.to_string(),
                    g.spp.to_string(),
                ]
            },
        );
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            r.bake,
            r.shape,
            r.map,
            grid[0],
            grid[1],
            grid[2],
            grid[3],
            r.pixels,
            sig(r.image_rel_rmse)
        );
    }
    md.push('\n');
}

/// The Pareto front of `bake` over (bytes, image error) of the glossy shapes together.
fn write_front(md: &mut String, rows: &[RdRow], bake: &str) {
    let _ = writeln!(
        md,
        "## Pareto front: {bake}\n\nThe {ALL_GLOSSY} rows no other row of this bake beats in \
         both bytes and image error.\n"
    );
    let _ = writeln!(
        md,
        "| precision | k | η | MiB on GPU | fetches/px | image rel. RMSE | PSNR dB | Eq. 2.4 | matrix rel. RMSE |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|");
    for i in front(rows, bake) {
        let r = &rows[i];
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            r.precision,
            r.k_asked,
            r.eta_asked,
            sig(r.mib()),
            r.fetches_per_pixel,
            sig(r.image_rel_rmse),
            sig(r.image_psnr_db),
            sig(r.eq24_error),
            sig(r.matrix_rel_rmse)
        );
    }
    md.push('\n');
}

/// The comparison at equal fetches and bytes: the glossy shapes together per k and
/// precision, then each shape's summary over every k.
fn write_comparisons(md: &mut String, rows: &[RdRow]) {
    let _ = writeln!(
        md,
        "## {CANDIDATE} against {REFERENCE} at equal fetches and equal bytes\n\n\
         Per k (equal fetches per pixel) and precision, each bake's points over η are a curve of \
         image error against bytes; each curve is interpolated in log bytes at the other's \
         points inside its range (never extrapolated). Ratio: {CANDIDATE} / {REFERENCE} image \
         error at equal bytes, geometric mean over the points compared; lower by = 1 − ratio.\n"
    );
    let _ = writeln!(
        md,
        "| k | fetches/px | precision | points | MiB {CANDIDATE} | MiB {REFERENCE} | ratio | lower by | ratio min–max |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|");
    let all = comparisons(rows, ALL_GLOSSY);
    for c in &all {
        let range = |(lo, hi): (f64, f64)| format!("{}–{}", sig(lo), sig(hi));
        let (ratio, lower, spread) = match c.mean_ratio() {
            Some(m) => {
                let lo = c.ratios.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = c.ratios.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                (
                    sig(m),
                    format!("{:.1}%", 100.0 * (1.0 - m)),
                    format!("{}–{}", sig(lo), sig(hi)),
                )
            }
            None => ("no shared bytes".into(), "—".into(), "—".into()),
        };
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {ratio} | {lower} | {spread} |",
            c.k,
            c.fetches_per_pixel,
            c.precision,
            c.ratios.len(),
            range(c.mib[0]),
            range(c.mib[1])
        );
    }
    md.push('\n');
    let _ = writeln!(
        md,
        "Per shape, the geometric mean of every ratio above over all k:\n"
    );
    let _ = writeln!(md, "| shape | precision | points | ratio | lower by |");
    let _ = writeln!(md, "|---|---|---|---|---|");
    let mut shapes: Vec<&str> = vec![ALL_GLOSSY];
    for r in rows.iter().filter(|r| !r.is_all_glossy()) {
        if !shapes.contains(&r.shape.as_str()) {
            shapes.push(&r.shape);
        }
    }
    for shape in shapes {
        let per_shape = comparisons(rows, shape);
        for precision in [Precision::F32, Precision::F16] {
            let ratios: Vec<f64> = per_shape
                .iter()
                .filter(|c| c.precision == precision)
                .flat_map(|c| c.ratios.iter().copied())
                .collect();
            let (ratio, lower) = match geometric_mean(&ratios) {
                Some(m) => (sig(m), format!("{:.1}%", 100.0 * (1.0 - m))),
                None => ("no shared bytes".into(), "—".into()),
            };
            let _ = writeln!(
                md,
                "| {shape} | {precision} | {} | {ratio} | {lower} |",
                ratios.len()
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolation_is_linear_in_log_log_and_never_extrapolates() {
        let c = [(1.0, 1.0), (100.0, 0.01)];
        let mid = interpolate_log(&c, 10.0).unwrap();
        assert!((mid - 0.1).abs() < 1e-12, "{mid}");
        assert_eq!(interpolate_log(&c, 1.0), Some(1.0));
        assert_eq!(interpolate_log(&c, 100.0), Some(0.01));
        assert_eq!(interpolate_log(&c, 0.5), None);
        assert_eq!(interpolate_log(&c, 101.0), None);
        assert_eq!(interpolate_log(&[], 1.0), None);
    }

    #[test]
    fn a_curve_half_as_wrong_everywhere_has_ratio_one_half() {
        // The candidate's points lie between the reference's; the reference's ends outside
        // the candidate's range are not compared.
        let reference = [(1.0, 0.4), (4.0, 0.2), (16.0, 0.1)];
        let candidate = [
            (2.0, 0.4 * 2f64.powf(-0.5) / 2.0),
            (8.0, 0.2 * 2f64.powf(-0.5) / 2.0),
        ];
        let ratios = ratios_at_equal_bytes(&candidate, &reference);
        assert_eq!(ratios.len(), 3, "{ratios:?}");
        for r in &ratios {
            assert!((r - 0.5).abs() < 1e-12, "{ratios:?}");
        }
        assert!(ratios_at_equal_bytes(&[(100.0, 1.0)], &reference).is_empty());
    }

    #[test]
    fn figures_keep_four_significant_digits() {
        assert_eq!(sig(0.012346), "0.01235");
        assert_eq!(sig(12.346), "12.35");
        assert_eq!(sig(12345.6), "12346");
        assert_eq!(sig(0.000_001_206_4), "1.206e-6");
        assert_eq!(sig(f64::NAN), "—");
    }
}
