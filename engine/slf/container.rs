//! The container both slfvk files share: the framing of their header, the checksums and the
//! positioned reads and writes. What differs between `.slfraw` and `.slf` is only what the
//! header says and how the payload is cut; this is everything else.
//!
//! # Framing
//!
//! ```text
//! offset 0   magic        8 bytes  one of the format's magics
//!        8   version      u32      ≥ 1, ≤ the format version this build writes
//!       12   header_len   u32      length H of the header body (≤ 16 MiB)
//!       16   header body  H bytes  the format's own
//!   16 + H   header_crc   u32      CRC-32 (IEEE) of bytes 0 .. 16 + H
//!   20 + H   payload      the format's own, each piece under its own CRC-32
//! ```
//!
//! A reader checks the magic, the version, the header length and its CRC before the body is
//! decoded, and the file length the header implies before any payload is read, so nothing is
//! allocated from an unchecked number. A [`Framing`] names the format's parts in the errors.
//!
//! Reads seek first, then read ([`read_at`]): a [`SharedFile`] lets threads share a reader
//! behind a lock that a panic cannot leave in an inconsistent state.
#![forbid(unsafe_code)]

use std::borrow::Cow;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::Path;
use std::sync::{Mutex, MutexGuard, PoisonError};

use anyhow::{ensure, Context, Result};

use super::codec::le_u32;

/// magic (8) + version (4) + header length (4), the start of both formats.
pub(super) const PREAMBLE_BYTES: u64 = 16;
/// The CRC-32 that follows the header body.
pub(super) const HEADER_CRC_BYTES: u64 = 4;
/// The longest header body a reader accepts or a writer produces.
pub(super) const MAX_HEADER_BYTES: u64 = 16 << 20;

/// What a format calls its parts, for the errors of [`Framing::read`] and
/// [`Framing::check_length`].
pub(super) struct Framing {
    /// The magics a reader accepts.
    pub magics: &'static [[u8; 8]],
    /// The newest version a reader accepts.
    pub version: u32,
    /// The file, after "not a slfvk": `raw bake`, `compressed SLF file`.
    pub file: &'static str,
    /// The header in full: `header`, `shape table`.
    pub header: &'static str,
    /// The header in a word: `header`, `table`.
    pub short: &'static str,
    /// The last piece of payload: `chunk`, `map block`.
    pub last_piece: &'static str,
}

/// A header as read by [`Framing::read`]: checked, not yet decoded.
pub(super) struct Framed {
    /// The file's magic, one of [`Framing::magics`].
    pub magic: [u8; 8],
    /// The file's format version, `1..=`[`Framing::version`].
    pub version: u32,
    /// Preamble, body and CRC: bytes `0..end`.
    bytes: Vec<u8>,
}

impl Framed {
    /// The header body.
    pub fn body(&self) -> &[u8] {
        &self.bytes[PREAMBLE_BYTES as usize..self.bytes.len() - HEADER_CRC_BYTES as usize]
    }

    /// Length of the header body.
    pub fn body_len(&self) -> u64 {
        self.body().len() as u64
    }

    /// Where the payload starts: right after the header CRC.
    pub fn end(&self) -> u64 {
        self.bytes.len() as u64
    }
}

/// Where the payload starts after a header body of `body_len` bytes.
pub(super) fn payload_start(body_len: u64) -> u64 {
    PREAMBLE_BYTES + body_len + HEADER_CRC_BYTES
}

/// Magic, `version`, body length, `body` and the CRC: the first bytes of a file. The caller
/// bounds `body` by [`MAX_HEADER_BYTES`].
pub(super) fn frame(magic: &[u8; 8], version: u32, body: &[u8]) -> Vec<u8> {
    let mut bytes = Vec::with_capacity(body.len() + 20);
    bytes.extend_from_slice(magic);
    bytes.extend_from_slice(&version.to_le_bytes());
    bytes.extend_from_slice(&(body.len() as u32).to_le_bytes());
    bytes.extend_from_slice(body);
    let crc = crc32fast::hash(&bytes);
    bytes.extend_from_slice(&crc.to_le_bytes());
    bytes
}

impl Framing {
    /// Reads and checks the preamble and header of `file` (`len` bytes long): magic, version,
    /// header length, header CRC.
    pub fn read(&self, file: &mut File, len: u64) -> Result<Framed> {
        ensure!(
            len >= PREAMBLE_BYTES,
            "truncated: {len} bytes, shorter than the {PREAMBLE_BYTES}-byte preamble"
        );
        let mut preamble = [0u8; PREAMBLE_BYTES as usize];
        read_at(file, 0, &mut preamble)?;
        let mut magic = [0u8; 8];
        magic.copy_from_slice(&preamble[..8]);
        ensure!(
            self.magics.contains(&magic),
            "not a slfvk {} (magic {:02x?}, expected {})",
            self.file,
            &preamble[..8],
            self.expected_magics()
        );
        let version = le_u32(&preamble[8..12]);
        ensure!(
            version <= self.version,
            "written by a newer slfvk (format version {version}; this build reads up to {})",
            self.version
        );
        ensure!(version >= 1, "invalid format version 0");
        let body_len = u64::from(le_u32(&preamble[12..16]));
        ensure!(
            body_len <= MAX_HEADER_BYTES,
            "corrupt {short}: {short} length {body_len} exceeds the {MAX_HEADER_BYTES}-byte limit",
            short = self.short
        );
        let end = payload_start(body_len);
        ensure!(
            end <= len,
            "truncated: the {} needs {end} bytes, the file has {len}",
            self.header
        );
        let mut bytes = vec![0u8; end as usize];
        read_at(file, 0, &mut bytes)?;
        let (covered, stored) = bytes.split_at(end as usize - HEADER_CRC_BYTES as usize);
        check_crc(covered, le_u32(stored)).with_context(|| format!("corrupt {}", self.header))?;
        Ok(Framed {
            magic,
            version,
            bytes,
        })
    }

    /// Checks that the payload the header implies ends exactly at the end of the file.
    pub fn check_length(&self, len: u64, end: u64) -> Result<()> {
        ensure!(
            len >= end,
            "truncated: the {} implies {end} bytes, the file has {len}",
            self.header
        );
        ensure!(
            len == end,
            "{} unexpected bytes after the last {}",
            len - end,
            self.last_piece
        );
        Ok(())
    }

    /// The magics as the error for a foreign file lists them: `"SLFRAW\0\0" or …`.
    fn expected_magics(&self) -> String {
        let quoted = |magic: &[u8; 8]| {
            let text: String = magic
                .iter()
                .map(|&b| match b {
                    0 => "\\0".to_string(),
                    b => char::from(b).to_string(),
                })
                .collect();
            format!("\"{text}\"")
        };
        let names: Vec<String> = self.magics.iter().map(quoted).collect();
        names.join(" or ")
    }
}

/// Checks `bytes` against the CRC-32 `stored`: "CRC-32 … stored, … computed" otherwise.
pub(super) fn check_crc(bytes: &[u8], stored: u32) -> Result<()> {
    let computed = crc32fast::hash(bytes);
    ensure!(
        computed == stored,
        "CRC-32 {stored:08x} stored, {computed:08x} computed"
    );
    Ok(())
}

/// Reads `buf.len()` bytes at `offset`.
pub(super) fn read_at(file: &mut File, offset: u64, buf: &mut [u8]) -> std::io::Result<()> {
    file.seek(SeekFrom::Start(offset))?;
    file.read_exact(buf)
}

/// Writes `bytes` at `offset`.
pub(super) fn write_at(file: &mut File, offset: u64, bytes: &[u8]) -> std::io::Result<()> {
    file.seek(SeekFrom::Start(offset))?;
    file.write_all(bytes)
}

/// Opens `path` for reading; returns the file and its length.
pub(super) fn open(path: &Path) -> Result<(File, u64)> {
    let file = File::open(path)?;
    let len = file.metadata()?.len();
    Ok((file, len))
}

/// A file that readers on several threads share: every read seeks first, so a lock poisoned
/// by a panic leaves nothing inconsistent behind and is taken over.
pub(super) struct SharedFile(Mutex<File>);

impl SharedFile {
    pub fn new(file: File) -> Self {
        Self(Mutex::new(file))
    }

    pub fn lock(&self) -> MutexGuard<'_, File> {
        self.0.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

/// Floats as little-endian bytes, borrowed where the machine is little-endian.
pub(super) fn f32_le_bytes(values: &[f32]) -> Cow<'_, [u8]> {
    if cfg!(target_endian = "little") {
        Cow::Borrowed(bytemuck::cast_slice(values))
    } else {
        Cow::Owned(values.iter().flat_map(|v| v.to_le_bytes()).collect())
    }
}

/// Turns floats read as little-endian bytes into native floats (a no-op on little-endian).
pub(super) fn f32_from_le_in_place(values: &mut [f32]) {
    if cfg!(target_endian = "big") {
        for value in values {
            *value = f32::from_bits(u32::from_le(value.to_bits()));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FRAMING: Framing = Framing {
        magics: &[*b"SLFRAW\0\0", *b"SLFPART\0"],
        version: 1,
        file: "raw bake",
        header: "header",
        short: "header",
        last_piece: "chunk",
    };

    #[test]
    fn foreign_magics_are_listed_as_the_formats_spell_them() {
        assert_eq!(
            FRAMING.expected_magics(),
            "\"SLFRAW\\0\\0\" or \"SLFPART\\0\""
        );
    }

    #[test]
    fn a_frame_is_preamble_body_and_the_crc_of_both() {
        let bytes = frame(b"SLFRAW\0\0", 1, b"body");
        assert_eq!(bytes.len() as u64, payload_start(4));
        assert_eq!(&bytes[16..20], b"body");
        let crc = crc32fast::hash(&bytes[..20]);
        assert_eq!(bytes[20..], crc.to_le_bytes());
    }
}
