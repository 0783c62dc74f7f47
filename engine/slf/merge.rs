//! Joining the shard files of a bake cut over machines (`slfvk bake --shard I/N`) into the
//! whole bake (`slfvk merge`).
//!
//! Why it looks the way it does:
//! - Everything is checked before anything is written: the shards must share one header
//!   (scene and settings hashes, seed, quality, shapes), one shard count, hold every index
//!   once, and their row ranges must cover every row of every shape exactly once. A mismatch
//!   names both files and what differs, so a shard of yesterday's scene is never joined in.
//! - The output is written by the same [`RawWriter`] a whole bake uses, each shape's rows in
//!   order, so it is byte-identical to a bake on one machine (the rows themselves are, see
//!   `bake::run`) and appears under its final name only when complete.
//! - An adaptive bake's cell statistics (format version 2) travel with their rows, so the
//!   merged file holds the statistics the whole bake would have.
//! - Rows are copied about one chunk ([`CHUNK_TARGET_BYTES`]) at a time: memory stays small
//!   for a bake of any size. The payload CRCs are checked as the rows are read.
//! - At most `MAX_OPEN_SHARDS` (64) shard files are open at once (a 4096-task array job would
//!   otherwise exceed the usual limit of 1024 open files); a shard reopened later must still
//!   have the header and rows it had when checked.

use super::raw::RawPart;
use super::raw::{partial_path, RawHeader, RawReader, RawWriter, CHUNK_TARGET_BYTES};
use anyhow::{bail, ensure, Context, Result};
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

/// Shard files kept open at once.
const MAX_OPEN_SHARDS: usize = 64;

/// What a merge did.
#[derive(Clone, Debug)]
pub struct MergeReport {
    pub shards: usize,
    pub rows: u64,
    pub bytes: u64,
}

/// Joins the shards `parts` into the whole bake `output`. Stops (with an error, writing
/// nothing under `output`) when `cancel` becomes true.
pub fn merge(parts: &[PathBuf], output: &Path, cancel: &AtomicBool) -> Result<MergeReport> {
    ensure!(!parts.is_empty(), "no shard files given");
    let shards = parts
        .iter()
        .map(|path| ShardFile::check(path))
        .collect::<Result<Vec<_>>>()?;
    refuse_output_among_inputs(output, parts)?;
    let header = check_same_bake(&shards)?;
    check_indices(&shards)?;
    let pieces = (0..header.shapes.len())
        .map(|shape| pieces_of(&shards, &header, shape))
        .collect::<Result<Vec<_>>>()?;
    let mut readers = OpenShards::new(&shards);

    let writer = RawWriter::open(output, &header, true)?;
    let result = copy_rows(writer, &header, &pieces, &mut readers, cancel);
    if result.is_err() {
        // A merge is cheap to redo: leave no partial file behind.
        let _ = std::fs::remove_file(partial_path(output));
    }
    let (rows, bytes) = result.with_context(|| format!("merging into {}", output.display()))?;
    Ok(MergeReport {
        shards: shards.len(),
        rows,
        bytes,
    })
}

/// Copies every piece, shape by shape in row order, then finishes the file; returns the rows
/// and bytes copied.
fn copy_rows(
    mut writer: RawWriter,
    header: &RawHeader,
    pieces: &[Vec<Piece>],
    readers: &mut OpenShards,
    cancel: &AtomicBool,
) -> Result<(u64, u64)> {
    let (mut rows_copied, mut bytes) = (0, 0);
    for (shape, shape_pieces) in pieces.iter().enumerate() {
        let row_bytes = header.shapes[shape].row_floats() as u64 * 4;
        let batch = (CHUNK_TARGET_BYTES / row_bytes).max(1) as usize;
        for piece in shape_pieces {
            let reader = readers.get(piece.reader)?;
            let mut done = 0;
            while done < piece.rows {
                ensure!(
                    !cancel.load(Ordering::SeqCst),
                    "interrupted: nothing was written; run merge again"
                );
                let count = batch.min(piece.rows - done);
                let (stored, first) = (piece.stored_first + done, piece.first + done);
                let rows = reader.read_rows(shape, stored, count)?;
                if header.adaptive.is_some() {
                    let stats = reader.read_stats(shape, stored, count)?;
                    writer.write_rows_with_stats(shape, first, &rows, &stats)?;
                } else {
                    writer.write_rows(shape, first, &rows)?;
                }
                done += count;
                rows_copied += count as u64;
                bytes += count as u64 * row_bytes;
            }
        }
    }
    writer.finish()?;
    Ok((rows_copied, bytes))
}

/// What merge knows of one shard file once it has been checked.
struct ShardFile {
    path: PathBuf,
    header: RawHeader,
    part: RawPart,
}

impl ShardFile {
    /// Opens and checks one shard (explaining an unfinished one), then closes it.
    fn check(path: &Path) -> Result<ShardFile> {
        if !path.exists() && partial_path(path).exists() {
            bail!(
                "{} does not exist but {} does: that shard is unfinished; run its bake command \
                 again to finish it",
                path.display(),
                partial_path(path).display()
            );
        }
        let reader = RawReader::open_shard(path)?;
        let part = reader
            .part()
            .cloned()
            .with_context(|| format!("{} is not a shard", path.display()))?;
        Ok(ShardFile {
            path: path.to_path_buf(),
            header: reader.header().clone(),
            part,
        })
    }
}

/// Readers of the checked shards, at most [`MAX_OPEN_SHARDS`] open, least recently used
/// closed first.
struct OpenShards<'a> {
    shards: &'a [ShardFile],
    open: VecDeque<(usize, RawReader)>,
}

impl<'a> OpenShards<'a> {
    fn new(shards: &'a [ShardFile]) -> Self {
        Self {
            shards,
            open: VecDeque::new(),
        }
    }

    fn get(&mut self, index: usize) -> Result<&RawReader> {
        let cached = self.open.iter().position(|(i, _)| *i == index);
        match cached.and_then(|at| self.open.remove(at)) {
            Some(entry) => self.open.push_front(entry),
            None => {
                let shard = &self.shards[index];
                let reader = RawReader::open_shard(&shard.path)?;
                ensure!(
                    *reader.header() == shard.header && reader.part() == Some(&shard.part),
                    "{} changed while it was being merged",
                    shard.path.display()
                );
                if self.open.len() == MAX_OPEN_SHARDS {
                    self.open.pop_back();
                }
                self.open.push_front((index, reader));
            }
        }
        Ok(&self.open[0].1)
    }
}

/// Merging into one of the inputs would replace a shard before the merge is known good.
fn refuse_output_among_inputs(output: &Path, parts: &[PathBuf]) -> Result<()> {
    let Ok(output) = output.canonicalize() else {
        return Ok(());
    };
    for part in parts {
        ensure!(
            part.canonicalize().ok().as_deref() != Some(output.as_path()),
            "the output {} is one of the shards; write the merged bake elsewhere",
            part.display()
        );
    }
    Ok(())
}

/// The header every shard shares, or an error naming the first two files that differ.
fn check_same_bake(shards: &[ShardFile]) -> Result<RawHeader> {
    let first = &shards[0];
    let (a, h) = (first.path.display(), &first.header);
    for other in &shards[1..] {
        let (b, o) = (other.path.display(), &other.header);
        if o.scene_hash != h.scene_hash {
            bail!(
                "{a} and {b} are shards of different scenes (scene hash {:016x} vs {:016x})",
                h.scene_hash,
                o.scene_hash
            );
        }
        if o.settings_hash != h.settings_hash {
            bail!(
                "{a} and {b} are shards of bakes with different settings (settings hash \
                 {:016x} vs {:016x})",
                h.settings_hash,
                o.settings_hash
            );
        }
        ensure!(
            o == h,
            "{a} and {b} are shards of bakes with a different seed, quality or shape plan \
             (seed {} vs {}, quality {} vs {})",
            h.seed,
            o.seed,
            h.quality,
            o.quality
        );
    }
    Ok(h.clone())
}

/// One shard count, every index once.
fn check_indices(shards: &[ShardFile]) -> Result<()> {
    let count = shards[0].part.count;
    let mut owner: Vec<Option<&Path>> = vec![None; count as usize];
    for shard in shards {
        let p = &shard.part;
        ensure!(
            p.count == count,
            "{} is {p}, but {} is {}: they come from bakes cut differently",
            shard.path.display(),
            shards[0].path.display(),
            shards[0].part
        );
        if let Some(earlier) = owner[p.index as usize] {
            bail!(
                "{} and {} are both {p}",
                earlier.display(),
                shard.path.display()
            );
        }
        owner[p.index as usize] = Some(&shard.path);
    }
    let missing: Vec<String> = (0..count)
        .filter(|&i| owner[i as usize].is_none())
        .map(|i| format!("{i}/{count}"))
        .collect();
    ensure!(
        missing.is_empty(),
        "shard{} {} {} missing (given {} of {count})",
        if missing.len() == 1 { "" } else { "s" },
        missing.join(", "),
        if missing.len() == 1 { "is" } else { "are" },
        shards.len()
    );
    Ok(())
}

/// A run of rows of one shape held by one shard: shape rows `first..first + rows`, stored in
/// that shard from row `stored_first`.
struct Piece {
    reader: usize,
    first: usize,
    stored_first: usize,
    rows: usize,
}

/// The pieces of shape `shape` in row order; they must tile its rows exactly.
fn pieces_of(shards: &[ShardFile], header: &RawHeader, shape: usize) -> Result<Vec<Piece>> {
    let mut pieces = Vec::new();
    for (index, shard) in shards.iter().enumerate() {
        let mut stored = 0;
        for range in &shard.part.ranges[shape] {
            let rows = range.len();
            pieces.push(Piece {
                reader: index,
                first: range.start as usize,
                stored_first: stored,
                rows,
            });
            stored += rows;
        }
    }
    pieces.sort_by_key(|p| p.first);
    let info = &header.shapes[shape];
    let name = |p: &Piece| shards[p.reader].path.display().to_string();
    let mut next = 0;
    let mut last: Option<&Piece> = None;
    for piece in &pieces {
        if piece.first < next {
            bail!(
                "shape '{}': rows {}..{} are in both {} and {}",
                info.name,
                piece.first,
                next.min(piece.first + piece.rows),
                last.map(name).unwrap_or_default(),
                name(piece)
            );
        }
        ensure!(
            piece.first == next,
            "shape '{}': rows {next}..{} are in no shard",
            info.name,
            piece.first
        );
        next = piece.first + piece.rows;
        last = Some(piece);
    }
    ensure!(
        next == info.rows(),
        "shape '{}': rows {next}..{} are in no shard",
        info.name,
        info.rows()
    );
    Ok(pieces)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::slf::raw::{RawPart, RawShapeInfo};
    use crate::slf::settings::{Compression, Grid, Sampling, ShapeSettings};
    use std::ops::Range;

    struct TempDir(PathBuf);

    impl TempDir {
        fn new(label: &str) -> TempDir {
            let dir =
                std::env::temp_dir().join(format!("slfvk-merge-{label}-{}", std::process::id()));
            let _ = std::fs::remove_dir_all(&dir);
            std::fs::create_dir_all(&dir).expect("temp dir");
            TempDir(dir)
        }
    }

    impl Drop for TempDir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    fn header(scene_hash: u64) -> RawHeader {
        let shape = |name: &str, x, z| RawShapeInfo {
            name: name.to_string(),
            settings: ShapeSettings {
                grid: Grid {
                    x,
                    y: 3,
                    z,
                    w: 2,
                    map: crate::math::DirectionMap::LatLong,
                },
                sampling: Sampling { s: 1, spp: 1 },
                compression: Compression { k: 1, clusters: 1 },
            },
        };
        RawHeader {
            scene_hash,
            settings_hash: 7,
            seed: 1,
            quality: "draft".to_string(),
            shapes: vec![shape("a", 5, 4), shape("b", 2, 1)],
            adaptive: None,
        }
    }

    /// Row `row` of shape `shape`: values that differ everywhere.
    fn row(header: &RawHeader, shape: usize, row: u32) -> Vec<f32> {
        let n = header.shapes[shape].row_floats();
        (0..n)
            .map(|i| (shape * 1000 + row as usize * 10 + i) as f32)
            .collect()
    }

    fn write_shard(path: &Path, header: &RawHeader, index: u32, ranges: Vec<Vec<Range<u32>>>) {
        write_shard_of(path, header, index, 3, ranges);
    }

    fn write_shard_of(
        path: &Path,
        header: &RawHeader,
        index: u32,
        count: u32,
        ranges: Vec<Vec<Range<u32>>>,
    ) {
        let part = RawPart {
            index,
            count,
            ranges: ranges.clone(),
        };
        let mut writer = RawWriter::open_part(path, header, part, true).expect("open part");
        for (shape, list) in ranges.iter().enumerate() {
            let mut stored = 0;
            for range in list {
                let rows: Vec<f32> = range.clone().flat_map(|r| row(header, shape, r)).collect();
                writer.write_rows(shape, stored, &rows).expect("write");
                stored += range.len();
            }
        }
        writer.finish().expect("finish");
    }

    /// Three shards of `header` (shape a: 15 rows, shape b: 6 rows).
    fn shards(dir: &Path, header: &RawHeader) -> Vec<PathBuf> {
        let plan = [
            vec![vec![0..4, 10..15], vec![]],
            vec![vec![4..10], vec![0..2]],
            vec![vec![], vec![2..6]],
        ];
        plan.into_iter()
            .enumerate()
            .map(|(i, ranges)| {
                let path = dir.join(format!("part{i}.slfraw"));
                write_shard(&path, header, i as u32, ranges);
                path
            })
            .collect()
    }

    fn merge_error(parts: &[PathBuf], output: &Path) -> String {
        let cancel = AtomicBool::new(false);
        format!("{:#}", merge(parts, output, &cancel).unwrap_err())
    }

    #[test]
    fn merged_shards_equal_the_whole_bake_byte_for_byte() {
        let dir = TempDir::new("equal");
        let header = header(1);
        let whole = dir.0.join("whole.slfraw");
        let mut writer = RawWriter::open(&whole, &header, true).unwrap();
        for (shape, info) in header.shapes.iter().enumerate() {
            let rows: Vec<f32> = (0..info.rows() as u32)
                .flat_map(|r| row(&header, shape, r))
                .collect();
            writer.write_rows(shape, 0, &rows).unwrap();
        }
        writer.finish().unwrap();
        let mut parts = shards(&dir.0, &header);
        parts.reverse();
        let merged = dir.0.join("merged.slfraw");
        let report = merge(&parts, &merged, &AtomicBool::new(false)).unwrap();
        assert_eq!(report.rows, 21);
        assert_eq!(
            std::fs::read(&merged).unwrap(),
            std::fs::read(&whole).unwrap()
        );
        // A shard is not a bake, a bake is not a shard.
        let error = format!("{:#}", RawReader::open(&parts[0]).err().unwrap());
        assert!(
            error.contains("join the shards with `slfvk merge`"),
            "{error}"
        );
        assert!(merge_error(std::slice::from_ref(&whole), &merged).contains("is a whole bake"));
    }

    #[test]
    fn more_shards_than_may_be_open_at_once_merge_in_order() {
        let dir = TempDir::new("many");
        let mut header = header(1);
        header.shapes.truncate(1);
        header.shapes[0].settings.grid.x = 100;
        header.shapes[0].settings.grid.y = 1;
        let count = MAX_OPEN_SHARDS as u32 + 16;
        // Shard i holds rows i and count + i: the second pass over the rows reopens shards
        // evicted during the first.
        let parts: Vec<PathBuf> = (0..count)
            .map(|i| {
                let path = dir.0.join(format!("p{i}.slfraw"));
                let mut ranges: Vec<Range<u32>> = std::iter::once(i..i + 1).collect();
                if count + i < 100 {
                    ranges.push(count + i..count + i + 1);
                }
                write_shard_of(&path, &header, i, count, vec![ranges]);
                path
            })
            .collect();
        let merged = dir.0.join("merged.slfraw");
        merge(&parts, &merged, &AtomicBool::new(false)).expect("merge");
        let expected: Vec<f32> = (0..100).flat_map(|r| row(&header, 0, r)).collect();
        let read = RawReader::open(&merged).unwrap().read_shape(0).unwrap();
        assert_eq!(read, expected);
    }

    #[test]
    fn mismatched_missing_and_overlapping_shards_are_refused_by_name() {
        let dir = TempDir::new("refuse");
        let header = header(1);
        let parts = shards(&dir.0, &header);
        let out = dir.0.join("out.slfraw");

        let error = merge_error(&parts[..2], &out);
        assert!(error.contains("shard 2/3 is missing"), "{error}");
        let twice = [parts[0].clone(), parts[1].clone(), parts[1].clone()];
        assert!(merge_error(&twice, &out).contains("are both shard 1/3"));

        let other = dir.0.join("other");
        std::fs::create_dir_all(&other).unwrap();
        let foreign = shards(&other, &self::header(2));
        let mixed = [parts[0].clone(), parts[1].clone(), foreign[2].clone()];
        let error = merge_error(&mixed, &out);
        assert!(
            error.contains("different scenes") && error.contains("other"),
            "{error}"
        );

        let overlap = dir.0.join("overlap.slfraw");
        write_shard(&overlap, &header, 2, vec![vec![8..9], vec![2..6]]);
        let error = merge_error(&[parts[0].clone(), parts[1].clone(), overlap], &out);
        assert!(error.contains("rows 8..9 are in both"), "{error}");

        let gap = dir.0.join("gap.slfraw");
        write_shard(&gap, &header, 2, vec![vec![], vec![3..6]]);
        let error = merge_error(&[parts[0].clone(), parts[1].clone(), gap], &out);
        assert!(error.contains("rows 2..3 are in no shard"), "{error}");

        assert!(merge_error(&parts, &parts[0]).contains("is one of the shards"));
        let cancelled = merge(&parts, &out, &AtomicBool::new(true)).unwrap_err();
        assert!(
            format!("{cancelled:#}").contains("interrupted"),
            "{cancelled:#}"
        );
        assert!(!out.exists() && !partial_path(&out).exists());
        std::fs::rename(&parts[2], partial_path(&parts[2])).unwrap();
        assert!(merge_error(&parts, &out).contains("that shard is unfinished"));
        assert!(!out.exists() && !partial_path(&out).exists());
    }
}
