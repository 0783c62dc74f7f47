//! Uploads and readbacks through staging buffers.
//!
//! Always through a host-visible staging buffer and a copy, even where (as on lavapipe) the
//! device memory is host-visible too: on a discrete GPU it is not.

use super::buffer::{Buffer, BufferDesc};
use super::commands::Recorder;
use super::device::{Device, SubmissionId};
use super::image::Image;
use super::sync::Access;
use anyhow::{bail, Result};
use std::sync::{Arc, OnceLock};

/// Data a recorder copies back to the host; read it after its submission.
pub struct Readback {
    buffer: Arc<Buffer>,
    submitted: Arc<OnceLock<SubmissionId>>,
    device: Arc<Device>,
}

/// The recorder's side of a [`Readback`]: learns its submission at submit time.
pub(crate) struct PendingReadback {
    pub submitted: Arc<OnceLock<SubmissionId>>,
}

impl Readback {
    /// Waits for the submission that recorded this readback and returns the bytes.
    pub fn bytes(&self) -> Result<Vec<u8>> {
        let Some(&id) = self.submitted.get() else {
            bail!(
                "readback {:?} read before its recorder was submitted",
                self.buffer.name()
            );
        };
        self.device.wait(id)?;
        Ok(self.buffer.read_mapped()?.to_vec())
    }
}

impl<'a> Recorder<'a> {
    /// Copies `bytes` (exactly the buffer's size) into `dst` through a staging buffer.
    pub fn upload_buffer(&mut self, dst: &'a Buffer, bytes: &[u8]) -> Result<()> {
        if bytes.len() as u64 != dst.size() {
            bail!(
                "upload of {} bytes into buffer {:?} of {} bytes",
                bytes.len(),
                dst.name(),
                dst.size()
            );
        }
        let staging = self.staging(bytes, dst.name())?;
        self.transfer_buffers(&staging, dst)?;
        self.owned.push(staging);
        Ok(())
    }

    /// Copies tightly packed texels (exactly the image's byte size) into all of `dst`.
    pub fn upload_image(&mut self, dst: &'a Image, bytes: &[u8]) -> Result<()> {
        if bytes.len() as u64 != dst.desc().byte_size() {
            bail!(
                "upload of {} bytes into image {:?} of {:?} {:?} ({} bytes)",
                bytes.len(),
                dst.name(),
                dst.desc().format,
                dst.desc().extent,
                dst.desc().byte_size()
            );
        }
        let staging = self.staging(bytes, dst.name())?;
        self.copy_buffer_to_image(&staging, dst)?;
        self.owned.push(staging);
        Ok(())
    }

    /// Records a copy of all of `src` to the host.
    pub fn readback_buffer(&mut self, src: &'a Buffer) -> Result<Readback> {
        let target = self.readback_target(src.size(), src.name())?;
        self.transfer_buffers(src, &target)?;
        self.finish_readback(target)
    }

    /// Records a copy of all of `src` to the host, tightly packed.
    pub fn readback_image(&mut self, src: &'a Image) -> Result<Readback> {
        let target = self.readback_target(src.desc().byte_size(), src.name())?;
        self.copy_image_to_buffer(src, &target)?;
        self.finish_readback(target)
    }

    fn staging(&self, bytes: &[u8], name: &str) -> Result<Arc<Buffer>> {
        let staging = Buffer::new(
            &self.device,
            BufferDesc::upload(bytes.len() as u64),
            &format!("{name} upload"),
        )?;
        // Host writes made before vkQueueSubmit are visible to the submission: no barrier.
        staging.write_mapped(bytes)?;
        Ok(Arc::new(staging))
    }

    fn readback_target(&self, size: u64, name: &str) -> Result<Arc<Buffer>> {
        Ok(Arc::new(Buffer::new(
            &self.device,
            BufferDesc::readback(size),
            &format!("{name} readback"),
        )?))
    }

    fn finish_readback(&mut self, target: Arc<Buffer>) -> Result<Readback> {
        // Makes the copy visible to host reads after the wait.
        self.transition(&[], &[], &[(&target, Access::HostRead)])?;
        let submitted = Arc::new(OnceLock::new());
        self.readbacks.push(PendingReadback {
            submitted: submitted.clone(),
        });
        self.owned.push(target.clone());
        Ok(Readback {
            buffer: target,
            submitted,
            device: self.device.clone(),
        })
    }
}

impl Device {
    /// Uploads `bytes` into `dst` and waits.
    pub fn write_buffer(self: &Arc<Self>, dst: &Buffer, bytes: &[u8]) -> Result<()> {
        let mut rec = Recorder::new(self, &format!("write {}", dst.name()))?;
        rec.upload_buffer(dst, bytes)?;
        let id = self.submit(rec)?;
        self.wait(id)
    }

    /// Downloads all of `src` and waits.
    pub fn read_buffer(self: &Arc<Self>, src: &Buffer) -> Result<Vec<u8>> {
        let mut rec = Recorder::new(self, &format!("read {}", src.name()))?;
        let readback = rec.readback_buffer(src)?;
        self.submit(rec)?;
        readback.bytes()
    }

    /// Uploads tightly packed texels into `dst` and waits.
    pub fn write_image(self: &Arc<Self>, dst: &Image, bytes: &[u8]) -> Result<()> {
        let mut rec = Recorder::new(self, &format!("write {}", dst.name()))?;
        rec.upload_image(dst, bytes)?;
        let id = self.submit(rec)?;
        self.wait(id)
    }

    /// Downloads all of `src`, tightly packed, and waits.
    pub fn read_image(self: &Arc<Self>, src: &Image) -> Result<Vec<u8>> {
        let mut rec = Recorder::new(self, &format!("read {}", src.name()))?;
        let readback = rec.readback_image(src)?;
        self.submit(rec)?;
        readback.bytes()
    }
}
