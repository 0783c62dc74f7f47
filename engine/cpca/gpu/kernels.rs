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

/// `power.comp`.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub struct PowerPush {
    pub dim: u32,
    pub terms: u32,
    pub active_terms: u32,
    pub max_iterations: u32,
    pub tolerance: f32,
    /// 1: start from the vectors in the buffer (a later round), 0: from hashed vectors.
    pub warm: u32,
}
const _: () = assert!(size_of::<PowerPush>() == 24);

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
    pub power: ComputePipeline,
    pub project: ComputePipeline,
    pub balance: ComputePipeline,
}

impl Kernels {
    pub fn new(device: &Arc<Device>) -> Result<Self> {
        let make = |shader: &ShaderCode, buffers: usize, push: usize, name: &str| {
            let bindings = vec![BindingKind::StorageBuffer; buffers];
            ComputePipeline::new(
                device,
                &ComputePipelineDesc {
                    shader,
                    bindings: &bindings,
                    push_constant_bytes: push as u32,
                },
                name,
            )
        };
        Ok(Self {
            row_mean: make(
                &shaders::ROW_MEAN_COMP,
                2,
                size_of::<RowPush>(),
                "cpca row mean",
            )?,
            residual: make(
                &shaders::RESIDUAL_COMP,
                2,
                size_of::<RowPush>(),
                "cpca residual",
            )?,
            assign: make(
                &shaders::ASSIGN_COMP,
                4,
                size_of::<AssignPush>(),
                "cpca assign",
            )?,
            update_centres: make(
                &shaders::UPDATE_CENTRES_COMP,
                7,
                size_of::<UpdatePush>(),
                "cpca update centres",
            )?,
            gather: make(
                &shaders::GATHER_COMP,
                3,
                size_of::<GatherPush>(),
                "cpca gather",
            )?,
            gram: make(&shaders::GRAM_COMP, 2, size_of::<GramPush>(), "cpca gram")?,
            power: make(
                &shaders::POWER_COMP,
                3,
                size_of::<PowerPush>(),
                "cpca power iteration",
            )?,
            project: make(
                &shaders::PROJECT_COMP,
                3,
                size_of::<ProjectPush>(),
                "cpca project",
            )?,
            balance: make(
                &shaders::BALANCE_COMP,
                2,
                size_of::<BalancePush>(),
                "cpca balance",
            )?,
        })
    }
}
