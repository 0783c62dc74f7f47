//! The Vulkan core on a real device (lavapipe in CI) under the validation layer: compute into
//! 3D images, sampled 3D images, bit-exact buffer round trips, offscreen rasterisation,
//! retirement of resources still in use, and errors at the call site for misuse.

mod common;

use slfvk::diagnose::{
    check_buffer_roundtrip, check_image_3d, check_raster, check_sampled_3d, CheckReport,
};
use slfvk::gpu::{
    Binding, BindingKind, Buffer, BufferDesc, ComputePipeline, ComputePipelineDesc, Format, Image,
    ImageDesc, ImageUsage, Recorder,
};
use slfvk::shaders::selfcheck as shaders;

fn assert_passed(report: &CheckReport) {
    assert!(
        report.passed(),
        "{}: {} of {} values wrong; first: {:?}",
        report.name,
        report.mismatches,
        report.checked,
        report.first_mismatch
    );
}

#[test]
fn compute_writes_3d_rgba32f_image_read_back_texel_by_texel() {
    let Some(gpu) = common::gpu("compute_writes_3d_rgba32f_image_read_back_texel_by_texel") else {
        return;
    };
    // Sides not multiples of the workgroup edge: the shader's bounds check is exercised.
    for extent in [[1, 1, 1], [4, 4, 4], [13, 7, 5], [33, 2, 17]] {
        let report = check_image_3d(&gpu.device, Format::Rgba32Float, extent).unwrap();
        assert_eq!(
            report.checked,
            extent.iter().map(|&e| u64::from(e)).product::<u64>()
        );
        assert_passed(&report);
    }
    gpu.finish();
}

#[test]
fn compute_writes_3d_rgba16f_and_r32ui_images_exactly() {
    let Some(gpu) = common::gpu("compute_writes_3d_rgba16f_and_r32ui_images_exactly") else {
        return;
    };
    for format in [Format::Rgba16Float, Format::R32Uint] {
        let report = check_image_3d(&gpu.device, format, [11, 5, 6]).unwrap();
        assert_passed(&report);
    }
    gpu.finish();
}

#[test]
fn sampled_3d_image_filters_linearly_between_texel_centres() {
    let Some(gpu) = common::gpu("sampled_3d_image_filters_linearly_between_texel_centres") else {
        return;
    };
    for extent in [[2, 2, 2], [8, 5, 6]] {
        assert_passed(&check_sampled_3d(&gpu.device, extent).unwrap());
    }
    gpu.finish();
}

#[test]
fn buffer_upload_shader_readback_round_trips_bit_exactly() {
    let Some(gpu) = common::gpu("buffer_upload_shader_readback_round_trips_bit_exactly") else {
        return;
    };
    for (count, seed) in [(1, 1), (63, 2), (64, 3), (65, 4), (100_003, 5)] {
        let report = check_buffer_roundtrip(&gpu.device, count, seed).unwrap();
        assert_eq!(report.checked, count as u64);
        assert_passed(&report);
    }
    gpu.finish();
}

#[test]
fn graphics_pipeline_draws_into_offscreen_image_with_depth_test() {
    let Some(gpu) = common::gpu("graphics_pipeline_draws_into_offscreen_image_with_depth_test")
    else {
        return;
    };
    for size in [[96, 64], [33, 101]] {
        let report = check_raster(&gpu.device, size).unwrap();
        // Nearly every pixel is compared; only those within 0.01 px of an edge are skipped.
        assert!(
            report.checked as f64 > 0.95 * f64::from(size[0] * size[1]),
            "{report:?}"
        );
        assert_passed(&report);
    }
    gpu.finish();
}

#[test]
fn resources_dropped_while_the_gpu_uses_them_are_freed_only_after_it_finishes() {
    let Some(gpu) = common::gpu("resources_dropped_while_the_gpu_uses_them") else {
        return;
    };
    let device = &gpu.device;
    let count = 1 << 20;
    let input = Buffer::new(device, BufferDesc::storage(count * 4), "in").unwrap();
    let output = Buffer::new(device, BufferDesc::storage(count * 4), "out").unwrap();
    let pipeline = ComputePipeline::new(
        device,
        &ComputePipelineDesc {
            shader: &shaders::XOR_WORDS_COMP,
            bindings: &[BindingKind::StorageBuffer, BindingKind::StorageBuffer],
            push_constant_bytes: 8,
        },
        "xor",
    )
    .unwrap();
    let mut rec = Recorder::new(device, "long job").unwrap();
    for _ in 0..8 {
        let push = [count as u32, 0x1234_5678];
        rec.dispatch(
            &pipeline,
            &[
                Binding::storage_read(&input),
                Binding::storage_write(&output),
            ],
            bytemuck::cast_slice(&push),
            [(count as u32).div_ceil(64), 1, 1],
        )
        .unwrap();
    }
    let id = device.submit(rec).unwrap();
    // Dropped while the job may still run: the validation layer would report a destroyed
    // in-use object if retirement freed them now.
    drop((input, output, pipeline));
    device.wait(id).unwrap();
    gpu.finish();
}

#[test]
fn misuse_is_an_error_at_the_call_site_not_a_validation_message() {
    let Some(gpu) = common::gpu("misuse_is_an_error_at_the_call_site") else {
        return;
    };
    let device = &gpu.device;
    let error = |r: anyhow::Result<()>| format!("{:#}", r.unwrap_err());

    let zero = Buffer::new(device, BufferDesc::storage(0), "empty").map(drop);
    assert!(error(zero).contains("size 0"));

    let limit = device.adapter().max_image_dimension_3d;
    let huge = Image::new(
        device,
        ImageDesc::new_3d(Format::Rgba32Float, [limit + 1, 1, 1]),
        "huge volume",
    );
    let message = error(huge.map(drop));
    assert!(
        message.contains("huge volume") && message.contains("exceeds"),
        "{message}"
    );

    let buffer = Buffer::new(device, BufferDesc::storage(256), "words").unwrap();
    let pipeline = ComputePipeline::new(
        device,
        &ComputePipelineDesc {
            shader: &shaders::XOR_WORDS_COMP,
            bindings: &[BindingKind::StorageBuffer, BindingKind::StorageBuffer],
            push_constant_bytes: 8,
        },
        "xor",
    )
    .unwrap();
    let image = Image::new(
        device,
        ImageDesc::new_3d(Format::Rgba32Float, [2, 2, 2]).usage(ImageUsage::STORAGE),
        "volume",
    )
    .unwrap();
    let mut rec = Recorder::new(device, "misuse").unwrap();
    let wrong_kind = rec.dispatch(
        &pipeline,
        &[Binding::storage_read(&buffer), Binding::image_write(&image)],
        &[0; 8],
        [1, 1, 1],
    );
    assert!(error(wrong_kind).contains("declares bindings"));
    let wrong_push = rec.dispatch(
        &pipeline,
        &[
            Binding::storage_read(&buffer),
            Binding::storage_write(&buffer),
        ],
        &[0; 4],
        [1, 1, 1],
    );
    assert!(error(wrong_push).contains("push-constant bytes"));
    assert!(error(rec.end_rendering()).contains("without begin_rendering"));
    let wrong_upload = rec.upload_buffer(&buffer, &[0; 3]);
    assert!(error(wrong_upload).contains("upload of 3 bytes"));
    // A recorder dropped unsubmitted releases its pools (checked by finish()).
    drop(rec);
    drop((buffer, pipeline, image));
    gpu.finish();
}
