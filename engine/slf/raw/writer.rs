//! Writing a raw bake as it is produced, resumably: "Writing contract" in the
//! [module docs](super).
#![forbid(unsafe_code)]

use std::ffi::OsString;
use std::fs::{File, OpenOptions};
use std::path::{Path, PathBuf};

use anyhow::{bail, ensure, Context, Result};

use super::header::{RawHeader, RawPart};
use super::layout::{check_chunk_header, encode_chunk_header, ShapeLayout, StoredHeader};
use super::stats::{CellStats, STATS_CRC_BYTES};
use crate::files::{commit, disk_full};
use crate::slf::container::{f32_le_bytes, read_at, write_at};

/// The file name the bake grows under until [`RawWriter::finish`]: `path` + `.partial`.
pub fn partial_path(path: &Path) -> PathBuf {
    let mut name = OsString::from(path.as_os_str());
    name.push(".partial");
    PathBuf::from(name)
}

/// Per-shape progress of a writer.
struct ShapeProgress {
    /// Rows handed over so far (the next row `write_rows` expects).
    next_row: u64,
    /// CRC of the current chunk's payload written so far.
    chunk_crc: crc32fast::Hasher,
    /// CRC of the current chunk's statistics written so far (format version 2).
    stats_crc: crc32fast::Hasher,
}

/// Writes a raw bake as it is produced, resumably. See the module docs for the contract.
pub struct RawWriter {
    path: PathBuf,
    partial: PathBuf,
    file: File,
    stored: StoredHeader,
    progress: Vec<ShapeProgress>,
    /// Set after a failed write: the file state is unknown until it is reopened and re-verified.
    failed: bool,
}

impl RawWriter {
    /// Starts `path` (writing to `path` + ".partial"), or resumes that partial file when its
    /// header equals `header` (a partial file of another scene/settings is an error naming both
    /// hashes; `fresh: true` discards it). A partial file torn inside its header (killed right at
    /// the start) is restarted silently, since it holds no rows. A file already at `path` is
    /// replaced only by [`RawWriter::finish`].
    pub fn open(path: &Path, header: &RawHeader, fresh: bool) -> Result<RawWriter> {
        Self::open_stored(path, header, None, fresh)
    }

    /// Like [`RawWriter::open`], for a shard holding `part`'s rows of each shape; rows are
    /// counted in the shard's stored order (its ranges concatenated).
    pub fn open_part(
        path: &Path,
        header: &RawHeader,
        part: RawPart,
        fresh: bool,
    ) -> Result<RawWriter> {
        Self::open_stored(path, header, Some(part), fresh)
    }

    fn open_stored(
        path: &Path,
        header: &RawHeader,
        part: Option<RawPart>,
        fresh: bool,
    ) -> Result<RawWriter> {
        let partial = partial_path(path);
        let stored = StoredHeader::canonical(header, part)
            .with_context(|| format!("invalid raw bake header for {}", path.display()))?;
        let header_bytes = stored.encode();
        let existing = if fresh {
            None
        } else {
            open_existing(&partial)?
        };
        let (file, resumed) = match existing {
            Some(mut file) => {
                let resume = check_resumable(&mut file, &partial, &header_bytes, &stored)?;
                (file, resume)
            }
            None => (create_partial(&partial)?, false),
        };
        let mut writer = RawWriter {
            path: path.to_path_buf(),
            partial,
            file,
            progress: (0..stored.layouts.len())
                .map(|_| ShapeProgress {
                    next_row: 0,
                    chunk_crc: crc32fast::Hasher::new(),
                    stats_crc: crc32fast::Hasher::new(),
                })
                .collect(),
            stored,
            failed: false,
        };
        if resumed {
            writer.verify_existing_chunks()?;
        } else {
            writer.start_fresh(&header_bytes)?;
        }
        Ok(writer)
    }

    /// Rows already safely on disk for shape `shape` (a resumed bake skips them): the count of
    /// leading complete rows. Right after [`RawWriter::open`] this counts only rows of complete,
    /// verified chunks; afterwards it is the row [`RawWriter::write_rows`] expects next (rows of
    /// a chunk still being filled are with the OS but not yet fsynced). Out of range: 0.
    pub fn rows_done(&self, shape: usize) -> usize {
        self.progress
            .get(shape)
            .map_or(0, |progress| progress.next_row as usize)
    }

    /// Appends rows `first..first + rows.len()/row_floats` of `shape`; must continue exactly at
    /// rows_done(shape). Each chunk completed by these rows is fsynced before returning. A bake
    /// with statistics (an adaptive header) takes its rows by [`RawWriter::write_rows_with_stats`].
    pub fn write_rows(&mut self, shape: usize, first: usize, rows: &[f32]) -> Result<()> {
        self.write(shape, first, rows, None)
    }

    /// [`RawWriter::write_rows`] for a bake with statistics: `stats` holds the cells of these
    /// rows, in the order of their values, and goes into the same chunks, under the same fsync.
    pub fn write_rows_with_stats(
        &mut self,
        shape: usize,
        first: usize,
        rows: &[f32],
        stats: &CellStats,
    ) -> Result<()> {
        self.write(shape, first, rows, Some(stats))
    }

    fn write(
        &mut self,
        shape: usize,
        first: usize,
        rows: &[f32],
        stats: Option<&CellStats>,
    ) -> Result<()> {
        self.check_not_failed()?;
        let (name, layout, count) = self.check_rows(shape, first, rows)?;
        self.check_stats(shape, &layout, count, stats)?;
        if let Err(error) = self.write_pieces(shape, &layout, rows, stats) {
            self.failed = true;
            return Err(self.explain_full(error)).with_context(|| {
                format!(
                    "writing rows {first}..{} of shape {shape} '{name}' to {}",
                    first as u64 + count,
                    self.partial.display()
                )
            });
        }
        Ok(())
    }

    /// After every row of every shape is written: fsync and rename `.partial` → `path`
    /// atomically ([`commit`]). Errors if incomplete.
    pub fn finish(self) -> Result<()> {
        self.check_not_failed()?;
        for (index, (progress, layout)) in
            self.progress.iter().zip(&self.stored.layouts).enumerate()
        {
            ensure!(
                progress.next_row == layout.rows,
                "cannot finish {}: shape {index} '{}' has {} of {} rows",
                self.path.display(),
                self.stored.header.shapes[index].name,
                progress.next_row,
                layout.rows
            );
        }
        let on_disk = self.on_disk();
        let needed = Some(self.stored.total_len);
        commit(self.file, &self.partial, &self.path)
            .map_err(|error| disk_full(&error, &self.partial, on_disk, needed).unwrap_or(error))
    }

    fn check_not_failed(&self) -> Result<()> {
        ensure!(
            !self.failed,
            "an earlier write to {} failed; reopen the bake to resume it",
            self.partial.display()
        );
        Ok(())
    }

    /// Checks that `rows` are whole rows of `shape` continuing at its next row and within it;
    /// returns the shape's name, its layout and the row count.
    fn check_rows(
        &self,
        shape: usize,
        first: usize,
        rows: &[f32],
    ) -> Result<(String, ShapeLayout, u64)> {
        let shapes = &self.stored.header.shapes;
        let info = shapes.get(shape).with_context(|| {
            format!(
                "shape {shape} does not exist in {} ({} shapes)",
                self.partial.display(),
                shapes.len()
            )
        })?;
        let layout = self.stored.layouts[shape];
        let row_floats = info.row_floats();
        let context = || {
            format!(
                "shape {shape} '{}' in {}",
                info.name,
                self.partial.display()
            )
        };
        ensure!(
            rows.len().is_multiple_of(row_floats),
            "{}: {} floats are not whole rows of {row_floats}",
            context(),
            rows.len()
        );
        let count = (rows.len() / row_floats) as u64;
        let expected = self.progress[shape].next_row;
        ensure!(
            first as u64 == expected,
            "{}: rows must continue at row {expected}, got row {first}",
            context()
        );
        ensure!(
            expected + count <= layout.rows,
            "{}: rows {first}..{} exceed the shape's {} rows",
            context(),
            expected + count,
            layout.rows
        );
        Ok((info.name.clone(), layout, count))
    }

    /// Checks that `stats` is given exactly when the file stores statistics, one per cell of
    /// the `count` rows.
    fn check_stats(
        &self,
        shape: usize,
        layout: &ShapeLayout,
        count: u64,
        stats: Option<&CellStats>,
    ) -> Result<()> {
        let info = &self.stored.header.shapes[shape];
        let context = || {
            format!(
                "shape {shape} '{}' in {}",
                info.name,
                self.partial.display()
            )
        };
        match (layout.has_stats(), stats) {
            (false, None) => Ok(()),
            (false, Some(_)) => bail!(
                "{}: cell statistics given for a bake without them (not adaptive)",
                context()
            ),
            (true, None) => bail!(
                "{}: an adaptive bake needs each row's cell statistics",
                context()
            ),
            (true, Some(stats)) => {
                let cells = count * info.columns() as u64;
                ensure!(
                    stats.len() as u64 == cells,
                    "{}: {} cell statistics for {count} rows of {} cells",
                    context(),
                    stats.len(),
                    info.columns()
                );
                Ok(())
            }
        }
    }

    fn start_fresh(&mut self, header_bytes: &[u8]) -> Result<()> {
        let file = &mut self.file;
        // Write first, then cut whatever a torn earlier start left behind.
        let result = write_at(file, 0, header_bytes)
            .and_then(|()| file.set_len(header_bytes.len() as u64))
            .and_then(|()| file.sync_all());
        result
            .map_err(|error| self.explain_full(error.into()))
            .with_context(|| format!("writing the header of {}", self.partial.display()))
    }

    /// Bytes of the partial file on disk (0 when that cannot be read).
    fn on_disk(&self) -> u64 {
        self.file.metadata().map_or(0, |m| m.len())
    }

    /// A disk-full error becomes the message naming the partial file, what is on disk and
    /// what the whole bake needs; any other error is returned as it is.
    fn explain_full(&self, error: anyhow::Error) -> anyhow::Error {
        let needed = Some(self.stored.total_len);
        disk_full(&error, &self.partial, self.on_disk(), needed).unwrap_or(error)
    }

    /// Sets each shape's progress to its leading run of valid chunks (header and payload CRC).
    fn verify_existing_chunks(&mut self) -> Result<()> {
        let len = self
            .file
            .metadata()
            .with_context(|| format!("reading the size of {}", self.partial.display()))?
            .len();
        let mut payload = Vec::new();
        for shape in 0..self.stored.layouts.len() {
            let layout = self.stored.layouts[shape];
            let mut valid = 0;
            while valid < layout.chunks
                && chunk_is_valid(&mut self.file, len, shape, &layout, valid, &mut payload)
                    .with_context(|| format!("verifying {}", self.partial.display()))?
            {
                valid += 1;
            }
            self.progress[shape].next_row = (valid * layout.chunk_rows).min(layout.rows);
        }
        if len > self.stored.total_len {
            self.file
                .set_len(self.stored.total_len)
                .with_context(|| format!("truncating {}", self.partial.display()))?;
        }
        Ok(())
    }

    /// Writes `rows` (continuing at the shape's next row) and their `stats`, closing every
    /// chunk they complete: statistics CRC, chunk header, then one fsync for all of it.
    fn write_pieces(
        &mut self,
        shape: usize,
        layout: &ShapeLayout,
        rows: &[f32],
        stats: Option<&CellStats>,
    ) -> Result<()> {
        let row_floats = (layout.row_bytes / 4) as usize;
        let columns = row_floats / 3;
        let mut rest = rows;
        let mut cell = 0;
        while !rest.is_empty() {
            let row = self.progress[shape].next_row;
            let chunk = row / layout.chunk_rows;
            let within = row - layout.chunk_first_row(chunk);
            let take =
                (layout.chunk_row_count(chunk) - within).min((rest.len() / row_floats) as u64);
            let (piece, tail) = rest.split_at(take as usize * row_floats);
            let bytes = f32_le_bytes(piece);
            write_at(
                &mut self.file,
                layout.payload_offset(chunk) + within * layout.row_bytes,
                &bytes,
            )?;
            if let Some(stats) = stats {
                let cells = cell..cell + take as usize * columns;
                let stat_bytes = stats.encode(cells.clone());
                let at = layout.stats_offset(chunk) + within * layout.stat_row_bytes;
                write_at(&mut self.file, at, &stat_bytes)?;
                self.progress[shape].stats_crc.update(&stat_bytes);
                cell = cells.end;
            }
            let progress = &mut self.progress[shape];
            progress.chunk_crc.update(&bytes);
            progress.next_row += take;
            if within + take == layout.chunk_row_count(chunk) {
                let crc =
                    std::mem::replace(&mut progress.chunk_crc, crc32fast::Hasher::new()).finalize();
                let stats_crc =
                    std::mem::replace(&mut progress.stats_crc, crc32fast::Hasher::new()).finalize();
                if layout.has_stats() {
                    let at = layout.stats_crc_offset(chunk);
                    write_at(&mut self.file, at, &stats_crc.to_le_bytes())?;
                }
                let chunk_header = encode_chunk_header(shape, layout, chunk, crc);
                write_at(&mut self.file, layout.chunk_offset(chunk), &chunk_header)?;
                self.file.sync_data()?;
            }
            rest = tail;
        }
        Ok(())
    }
}

/// Opens an existing partial file for resuming, or `None` when there is none.
fn open_existing(partial: &Path) -> Result<Option<File>> {
    match OpenOptions::new().read(true).write(true).open(partial) {
        Ok(file) => Ok(Some(file)),
        Err(error) if error.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(error) => {
            Err(error).with_context(|| format!("opening partial bake {}", partial.display()))
        }
    }
}

fn create_partial(partial: &Path) -> Result<File> {
    OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(true)
        .open(partial)
        .with_context(|| format!("creating {}", partial.display()))
}

/// Decides whether an existing partial file can be resumed (`true`), must be restarted because
/// it was torn inside its header (`false`), or belongs to another bake (an error).
fn check_resumable(
    file: &mut File,
    partial: &Path,
    header_bytes: &[u8],
    ours: &StoredHeader,
) -> Result<bool> {
    let len = file
        .metadata()
        .with_context(|| format!("reading the size of {}", partial.display()))?
        .len();
    let compare = header_bytes
        .len()
        .min(usize::try_from(len).unwrap_or(usize::MAX));
    let mut start = vec![0u8; compare];
    read_at(file, 0, &mut start)
        .with_context(|| format!("reading the header of {}", partial.display()))?;
    if start == header_bytes[..compare] {
        return Ok(compare == header_bytes.len());
    }
    let theirs = StoredHeader::read(file, len).with_context(|| {
        format!(
            "{} is not a resumable partial bake; pass fresh to discard it",
            partial.display()
        )
    })?;
    let (t, o) = (&theirs.header, &ours.header);
    if (t.scene_hash, t.settings_hash) != (o.scene_hash, o.settings_hash) {
        bail!(
            "{} is a partial bake of another scene or settings (its scene hash {:016x}, settings \
             hash {:016x}; this bake's scene hash {:016x}, settings hash {:016x}); pass fresh to \
             discard it",
            partial.display(),
            t.scene_hash,
            t.settings_hash,
            o.scene_hash,
            o.settings_hash
        );
    }
    bail!(
        "{} is a partial bake of the same scene and settings (scene hash {:016x}, settings hash \
         {:016x}) but a different seed, quality, shape plan, shard or chunk layout; pass fresh \
         to discard it",
        partial.display(),
        o.scene_hash,
        o.settings_hash
    )
}

/// Whether chunk `chunk` of `shape` is completely and correctly on disk: its header, its
/// payload and (format version 2) its statistics under their CRCs.
fn chunk_is_valid(
    file: &mut File,
    len: u64,
    shape: usize,
    layout: &ShapeLayout,
    chunk: u64,
    payload: &mut Vec<u8>,
) -> Result<bool> {
    let payload_len = layout.chunk_payload_len(chunk);
    if layout.chunk_end(chunk) > len {
        return Ok(false);
    }
    let mut chunk_header = [0u8; 32];
    read_at(file, layout.chunk_offset(chunk), &mut chunk_header)?;
    let Ok(stored_crc) = check_chunk_header(&chunk_header, shape, layout, chunk) else {
        return Ok(false);
    };
    payload.resize(payload_len as usize, 0);
    read_at(file, layout.payload_offset(chunk), payload)?;
    if crc32fast::hash(payload) != stored_crc {
        return Ok(false);
    }
    if !layout.has_stats() {
        return Ok(true);
    }
    payload.resize((layout.stats_len(chunk) + STATS_CRC_BYTES) as usize, 0);
    read_at(file, layout.stats_offset(chunk), payload)?;
    let (stats, crc) = payload.split_at(layout.stats_len(chunk) as usize);
    Ok(crc32fast::hash(stats).to_le_bytes() == crc)
}
