//! The plan's adaptive sampling (`--target-error`): the stop rule it carries, which `slfvk plan`
//! prints, the bake follows ([`crate::bake::run::bake`]) and the shards are balanced by.
#![forbid(unsafe_code)]

use super::BakePlan;
use crate::bake::adaptive::Adaptive;
use crate::scene::Scene;
use anyhow::Result;

impl BakePlan {
    /// This plan sampling adaptively to `percent` ([`Adaptive::for_scene`]), or with its
    /// planned spp when `None`. The stop rule goes into the `.slfraw` header's settings hash
    /// (`bake::run::raw_header`), so a bake is resumed or found in the cache only under the
    /// same rule.
    pub fn with_target_error(self, scene: &Scene, percent: Option<f32>) -> Result<BakePlan> {
        let adaptive = percent
            .map(|percent| Adaptive::for_scene(scene, percent))
            .transpose()?;
        Ok(BakePlan { adaptive, ..self })
    }
}
