//! The bake record: what a bake's plan predicted and what the bake achieved, kept beside the
//! `.slfraw` as `<file>.slfraw.json` so `slfvk info` can show both later.
//!
//! Why a file beside it instead of inside: the `.slfraw` is a fixed layout that a resumed
//! bake rewrites in place and that stays byte-identical for the same plan, while the record
//! holds wall-clock times that differ on every run. The record names the bake it belongs to by
//! the scene and settings hashes of the `.slfraw` header; `info` ignores a record whose hashes
//! are not the file's (a stale one from an earlier bake of another plan). It is written
//! atomically after the bake commits its file.
#![forbid(unsafe_code)]

use super::predict::Prediction;
use crate::files::write_bytes_atomically;
use crate::slf::raw::RawHeader;
use anyhow::{Context, Result};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

/// Version of the record's layout.
const RECORD_VERSION: u64 = 1;

/// What was predicted for one shape.
#[derive(Clone, Debug, PartialEq)]
pub struct ShapeRecord {
    pub name: String,
    pub seconds: f64,
    pub paths: f64,
    pub error_median: f64,
    pub error_p95: f64,
    pub error_rms: f64,
}

/// A bake's record.
#[derive(Clone, Debug, PartialEq)]
pub struct BakeRecord {
    pub scene_hash: u64,
    pub settings_hash: u64,
    /// `--budget` in seconds, when the plan came from one.
    pub budget_seconds: Option<f64>,
    /// The pilot's own time and paths.
    pub pilot_seconds: f64,
    pub pilot_paths: u64,
    /// The prediction: bake time, paths, bytes, RMS error over texels and per shape.
    pub predicted_seconds: f64,
    pub predicted_paths: f64,
    pub predicted_raw_bytes: u64,
    pub predicted_compressed_bytes: u64,
    pub predicted_rms_error: f64,
    pub shapes: Vec<ShapeRecord>,
    /// What this run of the bake did: seconds, paths, rows found already baked (a resumed
    /// bake's time covers only the rest).
    pub achieved_seconds: f64,
    pub achieved_paths: u64,
    pub rows_resumed: usize,
}

impl BakeRecord {
    /// The record of a bake of `header` predicted by `prediction`.
    pub fn new(header: &RawHeader, prediction: &Prediction) -> BakeRecord {
        BakeRecord {
            scene_hash: header.scene_hash,
            settings_hash: header.settings_hash,
            budget_seconds: None,
            pilot_seconds: 0.0,
            pilot_paths: 0,
            predicted_seconds: prediction.seconds,
            predicted_paths: prediction.paths,
            predicted_raw_bytes: prediction.raw_bytes,
            predicted_compressed_bytes: prediction.compressed_bytes,
            predicted_rms_error: prediction.rms_error,
            shapes: (prediction.shapes.iter())
                .map(|s| ShapeRecord {
                    name: s.name.clone(),
                    seconds: s.seconds,
                    paths: s.paths,
                    error_median: s.error.median,
                    error_p95: s.error.p95,
                    error_rms: s.error.rms,
                })
                .collect(),
            achieved_seconds: 0.0,
            achieved_paths: 0,
            rows_resumed: 0,
        }
    }

    /// Whether this record belongs to the bake of `header`.
    pub fn matches(&self, header: &RawHeader) -> bool {
        self.scene_hash == header.scene_hash && self.settings_hash == header.settings_hash
    }

    /// The record as JSON (hashes as hex strings: JSON numbers lose u64 precision).
    pub fn to_json(&self) -> Value {
        let shapes: Vec<Value> = (self.shapes.iter())
            .map(|s| {
                json!({"name": s.name, "seconds": s.seconds, "paths": s.paths,
                       "error_median": s.error_median, "error_p95": s.error_p95,
                       "error_rms": s.error_rms})
            })
            .collect();
        json!({
            "version": RECORD_VERSION,
            "scene_hash": format!("{:016x}", self.scene_hash),
            "settings_hash": format!("{:016x}", self.settings_hash),
            "budget_seconds": self.budget_seconds,
            "pilot": {"seconds": self.pilot_seconds, "paths": self.pilot_paths},
            "predicted": {"seconds": self.predicted_seconds, "paths": self.predicted_paths,
                          "raw_bytes": self.predicted_raw_bytes,
                          "compressed_bytes": self.predicted_compressed_bytes,
                          "rms_error": self.predicted_rms_error, "shapes": shapes},
            "achieved": {"seconds": self.achieved_seconds, "paths": self.achieved_paths,
                         "rows_resumed": self.rows_resumed},
        })
    }

    /// Reads a record from its JSON; the error names what is missing or wrong.
    pub fn from_json(value: &Value) -> Result<BakeRecord> {
        let version = value["version"].as_u64().context("no \"version\"")?;
        anyhow::ensure!(
            version == RECORD_VERSION,
            "record version {version}, this slfvk reads {RECORD_VERSION}"
        );
        let hash = |key: &str| -> Result<u64> {
            let text = value[key].as_str().with_context(|| format!("no {key:?}"))?;
            u64::from_str_radix(text, 16).with_context(|| format!("{key:?} {text:?} is not hex"))
        };
        let number = |v: &Value, key: &str| -> Result<f64> {
            v[key]
                .as_f64()
                .with_context(|| format!("no number {key:?}"))
        };
        let predicted = &value["predicted"];
        let achieved = &value["achieved"];
        let shapes = (predicted["shapes"].as_array())
            .context("no \"predicted\".\"shapes\"")?
            .iter()
            .map(|s| {
                Ok(ShapeRecord {
                    name: s["name"]
                        .as_str()
                        .context("a shape without \"name\"")?
                        .into(),
                    seconds: number(s, "seconds")?,
                    paths: number(s, "paths")?,
                    error_median: number(s, "error_median")?,
                    error_p95: number(s, "error_p95")?,
                    error_rms: number(s, "error_rms")?,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(BakeRecord {
            scene_hash: hash("scene_hash")?,
            settings_hash: hash("settings_hash")?,
            budget_seconds: value["budget_seconds"].as_f64(),
            pilot_seconds: number(&value["pilot"], "seconds")?,
            pilot_paths: number(&value["pilot"], "paths")? as u64,
            predicted_seconds: number(predicted, "seconds")?,
            predicted_paths: number(predicted, "paths")?,
            predicted_raw_bytes: number(predicted, "raw_bytes")? as u64,
            predicted_compressed_bytes: number(predicted, "compressed_bytes")? as u64,
            predicted_rms_error: number(predicted, "rms_error")?,
            shapes,
            achieved_seconds: number(achieved, "seconds")?,
            achieved_paths: number(achieved, "paths")? as u64,
            rows_resumed: number(achieved, "rows_resumed")? as usize,
        })
    }
}

/// Where the record of the bake at `raw` lives: `<raw>.json`.
pub fn record_path(raw: &Path) -> PathBuf {
    let mut name = raw.as_os_str().to_owned();
    name.push(".json");
    PathBuf::from(name)
}

/// Writes `record` beside the bake at `raw` (atomically).
pub fn write_record(raw: &Path, record: &BakeRecord) -> Result<()> {
    let text = serde_json::to_string_pretty(&record.to_json()).context("encoding the record")?;
    write_bytes_atomically(&record_path(raw), text.as_bytes())
}

/// The record beside the bake at `raw`, if there is one; an unreadable or damaged record is
/// an error naming the file.
pub fn read_record(raw: &Path) -> Result<Option<BakeRecord>> {
    let path = record_path(raw);
    let text = match std::fs::read_to_string(&path) {
        Ok(text) => text,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
    };
    let value: Value =
        serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))?;
    BakeRecord::from_json(&value)
        .map(Some)
        .with_context(|| format!("{}: not a bake record", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record() -> BakeRecord {
        BakeRecord {
            scene_hash: u64::MAX - 3,
            settings_hash: 0x0123_4567_89ab_cdef,
            budget_seconds: Some(90.0),
            pilot_seconds: 1.5,
            pilot_paths: 80_000,
            predicted_seconds: 60.0,
            predicted_paths: 4.0e7,
            predicted_raw_bytes: 1 << 30,
            predicted_compressed_bytes: 1 << 20,
            predicted_rms_error: 0.02,
            shapes: vec![ShapeRecord {
                name: "wall".into(),
                seconds: 60.0,
                paths: 4.0e7,
                error_median: 0.01,
                error_p95: 0.03,
                error_rms: 0.02,
            }],
            achieved_seconds: 58.0,
            achieved_paths: 40_000_000,
            rows_resumed: 0,
        }
    }

    #[test]
    fn a_record_round_trips_through_its_file_and_a_damaged_one_names_the_file() {
        let dir = std::env::temp_dir().join(format!("slfvk-record-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let raw = dir.join("bake.slfraw");
        assert_eq!(read_record(&raw).unwrap(), None);
        write_record(&raw, &record()).unwrap();
        assert_eq!(read_record(&raw).unwrap(), Some(record()));
        std::fs::write(record_path(&raw), "{\"version\": 1}").unwrap();
        let e = format!("{:#}", read_record(&raw).unwrap_err());
        assert!(e.contains("bake.slfraw.json: not a bake record: no"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
