//! The CPCA compute pipelines and their push constants, declared once (STYLE rule 5): each
//! `*Push` mirrors the `push_constant` block of the shader of the same name.

use crate::gpu::{BindingKind, ComputePipeline, ComputePipelineDesc, Device, ShaderCode};
use crate::shaders::cpca as shaders;
use anyhow::Result;
use bytemuck::{Pod, Zeroable};
use std::mem::size_of;
use std::sync::Arc;

/// `row_mean.comp`, `residual.comp`.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub struct RowPush {
    pub rows: u32,
    pub columns: u32,
}
const _: () = assert!(size_of::<RowPush>() == 8);

/// `assign.comp`.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub struct AssignPush {
    pub rows: u32,
    pub dims: u32,
    pub clusters: u32,
}
const _: () = assert!(size_of::<AssignPush>() == 12);

/// `update_centres.comp`.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub struct UpdatePush {
    pub dims: u32,
    pub pieces: u32,
    pub piece: u32,
    /// Bit 0: first piece (start the sums), bit 1: last piece (write the centres).
    pub flags: u32,
}
const _: () = assert!(size_of::<UpdatePush>() == 16);

/// `gather.comp`.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub struct GatherPush {
    pub columns: u32,
    pub list_offset: u32,
    pub count: u32,
    pub dst_row: u32,
    pub channel: u32,
}
const _: () = assert!(size_of::<GatherPush>() == 20);

/// `gram.comp`: mode 0 is AᵀA, mode 1 is AAᵀ.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub struct GramPush {
    pub rows: u32,
    pub cols: u32,
    pub mode: u32,
    pub accumulate: u32,
}
const _: () = assert!(size_of::<GramPush>() == 16);

/// `block_product.comp`: Y = A X, one step of the block power iteration.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub struct BlockPush {
    pub dim: u32,
    pub columns: u32,
}
const _: () = assert!(size_of::<BlockPush>() == 8);

/// `project.comp`: mode 0 is U = A E, mode 1 is V = Aᵀ E.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub struct ProjectPush {
    pub rows: u32,
    pub cols: u32,
    pub terms: u32,
    pub mode: u32,
    pub out_row: u32,
}
const _: () = assert!(size_of::<ProjectPush>() == 20);

/// `balance.comp`.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub struct BalancePush {
    pub u_rows: u32,
    pub v_rows: u32,
    pub terms: u32,
}
const _: () = assert!(size_of::<BalancePush>() == 12);

/// Every CPCA pipeline, created once per compression.
pub struct Kernels {
    pub row_mean: ComputePipeline,
    pub residual: ComputePipeline,
    pub assign: ComputePipeline,
    pub update_centres: ComputePipeline,
    pub gather: ComputePipeline,
    pub gram: ComputePipeline,
    pub block_product: ComputePipeline,
    pub project: ComputePipeline,
    pub balance: ComputePipeline,
}

impl Kernels {
    /// Creates every pipeline on `device`.
    pub fn new(device: &Arc<Device>) -> Result<Self> {
        Ok(Self {
            row_mean: pipeline::<RowPush>(device, &shaders::ROW_MEAN_COMP, 2, "cpca row mean")?,
            residual: pipeline::<RowPush>(device, &shaders::RESIDUAL_COMP, 2, "cpca residual")?,
            assign: pipeline::<AssignPush>(device, &shaders::ASSIGN_COMP, 4, "cpca assign")?,
            update_centres: pipeline::<UpdatePush>(
                device,
                &shaders::UPDATE_CENTRES_COMP,
                7,
                "cpca update centres",
            )?,
            gather: pipeline::<GatherPush>(device, &shaders::GATHER_COMP, 3, "cpca gather")?,
            gram: pipeline::<GramPush>(device, &shaders::GRAM_COMP, 2, "cpca gram")?,
            block_product: pipeline::<BlockPush>(
                device,
                &shaders::BLOCK_PRODUCT_COMP,
                3,
                "cpca block product",
            )?,
            project: pipeline::<ProjectPush>(device, &shaders::PROJECT_COMP, 3, "cpca project")?,
            balance: pipeline::<BalancePush>(device, &shaders::BALANCE_COMP, 2, "cpca balance")?,
        })
    }
}

/// The compute pipeline of `shader` with `buffers` storage-buffer bindings and the push
/// constants `Push`.
fn pipeline<Push>(
    device: &Arc<Device>,
    shader: &ShaderCode,
    buffers: usize,
    name: &str,
) -> Result<ComputePipeline> {
    let bindings = vec![BindingKind::StorageBuffer; buffers];
    ComputePipeline::new(
        device,
        &ComputePipelineDesc {
            shader,
            bindings: &bindings,
            push_constant_bytes: size_of::<Push>() as u32,
        },
        name,
    )
}
