//! Atomic file output: every file slfvk writes goes to a temporary file beside its final
//! name, is synced, then renamed over it and the directory synced ([`commit`]), so an error
//! or a crash never leaves a half-written file under the final name and never destroys what
//! was there before.
//!
//! A full disk is the write error a user meets most and can fix, so it is not left as an OS
//! error somewhere down a context chain: the temporary file counts the bytes that reached it
//! and notices `ENOSPC` / `EFBIG` / `EDQUOT` itself (an encoder in between may wrap the
//! `io::Error` in its own type), and the error becomes a [`DiskFull`] naming the final path
//! and the bytes written. `.slfraw` bakes, which grow in place under `.partial`, report the
//! same error through [`disk_full`].
#![forbid(unsafe_code)]

use anyhow::{Context, Result};
use std::fmt;
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// A write ran out of space: the file system is full, the file hit the size limit
/// (`RLIMIT_FSIZE`, the file system's largest file) or the user's quota.
#[derive(Debug)]
pub struct DiskFull {
    /// The file being written (its final name).
    pub path: PathBuf,
    /// Bytes that had reached the file when the write failed.
    pub written: u64,
    /// Bytes the whole file needs, where known in advance.
    pub needed: Option<u64>,
    /// What the OS said (`No space left on device`, `File too large`, …).
    pub source: std::io::Error,
}

impl fmt::Display for DiskFull {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "disk full while writing {} ({} bytes written",
            self.path.display(),
            self.written
        )?;
        if let Some(needed) = self.needed {
            write!(f, " of {needed} needed")?;
        }
        write!(
            f,
            "; the OS says: {}); free some space and run the command again",
            self.source
        )
    }
}

impl std::error::Error for DiskFull {}

/// Whether `error` means "no more room": `ENOSPC`, `EFBIG` or `EDQUOT`.
pub fn is_disk_full(error: &std::io::Error) -> bool {
    use std::io::ErrorKind;
    matches!(
        error.kind(),
        ErrorKind::StorageFull | ErrorKind::FileTooLarge | ErrorKind::QuotaExceeded
    )
}

/// When `error` (or anything in its chain) is a disk-full `io::Error`, the [`DiskFull`] error
/// for `path`; otherwise `None`.
pub fn disk_full(
    error: &anyhow::Error,
    path: &Path,
    written: u64,
    needed: Option<u64>,
) -> Option<anyhow::Error> {
    let io = error
        .chain()
        .filter_map(|e| e.downcast_ref::<std::io::Error>())
        .find(|e| is_disk_full(e))?;
    Some(anyhow::Error::new(DiskFull {
        path: path.to_path_buf(),
        written,
        needed,
        source: clone(io),
    }))
}

/// The temporary file behind the buffered writer [`write_atomically`] hands out: counts the
/// bytes that reach it and keeps the first disk-full error, whatever wraps it later.
pub struct OutputFile {
    file: File,
    written: u64,
    full: Option<std::io::Error>,
}

impl OutputFile {
    fn note(&mut self, error: &std::io::Error) {
        if self.full.is_none() && is_disk_full(error) {
            self.full = Some(clone(error));
        }
    }
}

impl Write for OutputFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let written = self.file.write(buf);
        match &written {
            Ok(n) => self.written += *n as u64,
            Err(e) => self.note(e),
        }
        written
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.file.flush()
    }
}

impl Seek for OutputFile {
    fn seek(&mut self, position: SeekFrom) -> std::io::Result<u64> {
        self.file.seek(position)
    }
}

/// The temporary name used while writing `path`.
fn temporary_name(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.{}.tmp", std::process::id()))
}

/// Writes `path` atomically with `write`, which receives a buffered writer.
pub fn write_atomically(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<OutputFile>) -> Result<()>,
) -> Result<()> {
    write_atomically_sized(path, None, write)
}

/// Writes `bytes` to `path` atomically.
pub fn write_bytes_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomically_sized(path, Some(bytes.len() as u64), |w| Ok(w.write_all(bytes)?))
}

/// [`write_atomically`], knowing the final size (`needed`) for the disk-full message.
fn write_atomically_sized(
    path: &Path,
    needed: Option<u64>,
    write: impl FnOnce(&mut BufWriter<OutputFile>) -> Result<()>,
) -> Result<()> {
    let temporary = temporary_name(path);
    let mut written = 0;
    let mut full = None;
    let result = (|| {
        let file = File::create(&temporary)
            .with_context(|| format!("creating {}", temporary.display()))?;
        let mut writer = BufWriter::new(OutputFile {
            file,
            written: 0,
            full: None,
        });
        let wrote = write(&mut writer).and_then(|()| {
            writer
                .flush()
                .with_context(|| format!("writing {}", temporary.display()))
        });
        let output = writer.get_mut();
        (written, full) = (output.written, output.full.take());
        wrote?;
        let output = writer.into_inner().map_err(|e| e.into_error())?;
        // Space may be allocated only at the sync (delayed allocation, network file systems):
        // the chain check below finds a disk-full error there too.
        commit(output.file, &temporary, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&temporary);
    }
    result.map_err(|error| match full {
        Some(source) => anyhow::Error::new(DiskFull {
            path: path.to_path_buf(),
            written,
            needed,
            source,
        }),
        None => disk_full(&error, path, written, needed)
            .unwrap_or_else(|| error.context(format!("writing {}", path.display()))),
    })
}

/// Makes `temporary`, whose contents `file` has written, the file `path`, durably: fsyncs the
/// file, renames it over `path`, then fsyncs the directory so that the rename itself survives
/// a crash or a power loss. Every file slfvk writes ends here: [`write_atomically`]'s and the
/// raw bake's `.partial`.
pub fn commit(file: File, temporary: &Path, path: &Path) -> Result<()> {
    file.sync_all()
        .with_context(|| format!("syncing {}", temporary.display()))?;
    drop(file);
    std::fs::rename(temporary, path)
        .with_context(|| format!("renaming {} to {}", temporary.display(), path.display()))?;
    sync_parent_dir(path)
}

/// Makes a rename durable: on Unix the directory entry is fsynced too.
fn sync_parent_dir(path: &Path) -> Result<()> {
    if cfg!(unix) {
        let parent = match path.parent() {
            Some(parent) if !parent.as_os_str().is_empty() => parent,
            _ => Path::new("."),
        };
        File::open(parent)
            .and_then(|dir| dir.sync_all())
            .with_context(|| format!("flushing directory {}", parent.display()))?;
    }
    Ok(())
}

/// An `io::Error` with the same kind and message (`io::Error` is not `Clone`).
fn clone(error: &std::io::Error) -> std::io::Error {
    std::io::Error::new(error.kind(), error.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn test_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("slfvk-files-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn a_failed_write_keeps_the_old_file_and_leaves_no_temporary() {
        let dir = test_dir("failed");
        let path = dir.join("out.txt");
        write_bytes_atomically(&path, b"old").unwrap();
        let failed = write_atomically(&path, |w| {
            w.write_all(b"half")?;
            anyhow::bail!("encoder gave up")
        });
        let message = format!("{:#}", failed.unwrap_err());
        assert!(message.contains("out.txt"), "{message}");
        assert!(!message.contains("disk full"), "{message}");
        assert_eq!(std::fs::read(&path).unwrap(), b"old");
        assert!(!temporary_name(&path).exists());
        write_bytes_atomically(&path, b"new").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"new");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_disk_full_error_wrapped_by_an_encoder_is_reported_with_the_path_and_bytes() {
        let dir = test_dir("full");
        let path = dir.join("image.exr");
        write_bytes_atomically(&path, b"old").unwrap();
        // An encoder that turns the io::Error into a string, as exr's and png's errors do.
        let failed = write_atomically(&path, |w| {
            w.write_all(&[7; 10])?;
            w.flush()?;
            let full = std::io::Error::from(std::io::ErrorKind::StorageFull);
            w.get_mut().note(&full);
            anyhow::bail!("encoding EXR: {full}")
        });
        let error = failed.unwrap_err();
        let full = error.downcast_ref::<DiskFull>().expect("a DiskFull error");
        assert_eq!((full.written, full.needed), (10, None));
        let message = format!("{error:#}");
        assert!(
            message.starts_with(&format!(
                "disk full while writing {} (10 bytes written",
                path.display()
            )),
            "{message}"
        );
        assert_eq!(std::fs::read(&path).unwrap(), b"old");
        assert!(!temporary_name(&path).exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn only_no_space_too_large_and_quota_count_as_disk_full() {
        // ENOSPC, EFBIG, EDQUOT; then ENOENT, EACCES, EIO.
        for errno in [28, 27, 122] {
            assert!(is_disk_full(&std::io::Error::from_raw_os_error(errno)));
        }
        for errno in [2, 13, 5] {
            assert!(!is_disk_full(&std::io::Error::from_raw_os_error(errno)));
        }
    }
}
