//! The canary of `tools/test.sh`'s synchronization-validation pass: with
//! `SLFVK_VALIDATION=sync` it records a hazard on purpose (two transfer writes to one buffer
//! with no barrier between them, which the recorder's access tracking would never allow) and
//! requires the layer to report `SYNC-HAZARD-WRITE-AFTER-WRITE`. Zero messages in that pass
//! then mean "no hazards", not "synchronization validation was never switched on". Outside
//! that pass it prints a SKIP line.

use super::{is_no_device, Buffer, BufferDesc, Device, Recorder};
use std::io::Write as _;

#[test]
fn synchronization_validation_reports_a_write_after_write_hazard() {
    if std::env::var("SLFVK_VALIDATION").as_deref() != Ok("sync") {
        let _ = writeln!(
            std::io::stderr(),
            "SKIP synchronization_validation_canary: runs with SLFVK_VALIDATION=sync (tools/test.sh)"
        );
        return;
    }
    let device = match Device::open_default() {
        Ok(device) => device,
        Err(e) if is_no_device(&e) && std::env::var("SLFVK_REQUIRE_GPU").as_deref() != Ok("1") => {
            let _ = writeln!(
                std::io::stderr(),
                "SKIP synchronization_validation_canary: {e:#}"
            );
            return;
        }
        Err(e) => panic!("{e:#}"),
    };
    let diagnostics = device.diagnostics();
    let buffer = Buffer::new(&device, BufferDesc::storage(256), "canary").unwrap();
    let recorder = Recorder::new(&device, "canary hazard").unwrap();
    // SAFETY: a valid command buffer in the recording state and a buffer with TRANSFER_DST
    // usage (every Buffer has it); the missing barrier is the point, and the buffer outlives
    // the submission (waited for below).
    unsafe {
        device
            .raw
            .cmd_fill_buffer(recorder.cmd, buffer.raw, 0, 256, 1);
        device
            .raw
            .cmd_fill_buffer(recorder.cmd, buffer.raw, 0, 256, 2);
    }
    let submission = device.submit(recorder).unwrap();
    device.wait(submission).unwrap();
    drop(buffer);
    drop(device);
    let messages = diagnostics.messages();
    assert!(
        messages
            .iter()
            .any(|m| m.contains("SYNC-HAZARD-WRITE-AFTER-WRITE")),
        "synchronization validation is not on: no hazard reported, messages {messages:?}"
    );
}
