//! The settings vocabulary of a surface light field (DESIGN §1): one name for each of the
//! eight numbers every stage speaks of, and the direction map the Z×W grid lies on, from the
//! planner through both files to the renderers.
//!
//! - [`Grid`]: X×Y points (the rows of F) and Z×W directions (its columns) on a map.
//! - [`Sampling`]: s×s sub-directions per direction, spp paths per sub-direction.
//! - [`Compression`]: k PCA terms, η clusters.
//! - [`ShapeSettings`]: the three together, what a plan, a raw bake and a compressed file
//!   say about one shape (a compressed file's `compression` is what was actually used).
//! - [`SettingsOverrides`]: an `Option` per setting, what glTF `extras.slf`, the command line
//!   (`--x … --clusters`, `--spp`) and the planner exchange.
//!
//! The overrides are the command line's flags too (`clap::Args`), so a setting added here is
//! a flag, an `extras.slf` key and a planner input at once, and the three cannot drift apart.
//! `extras.slf` takes every key but `spp` ([`EXTRAS_KEYS`]): samples are the bake's effort, a
//! choice of whoever runs it, not a property of the asset.
//!
//! The field order x, y, z, w, s, k, clusters, spp is the one every listing uses (the plan's
//! reasons, error messages); each file format keeps its own order on disk. The map is not a
//! number: it is `map` beside them (`--map`, `extras.slf.map`, a name of [`DirectionMap`]).
#![forbid(unsafe_code)]

use crate::math::{DirectionGrid, DirectionMap};

/// The sampling grid of one shape: X×Y points in texture space, Z×W directions.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Grid {
    /// Spatial samples along texture u.
    pub x: u32,
    /// Spatial samples along texture v.
    pub y: u32,
    /// Direction samples along the map's first coordinate (lat-long: azimuth).
    pub z: u32,
    /// Direction samples along its second (lat-long: polar angle).
    pub w: u32,
    /// The direction map the Z×W grid lies on.
    pub map: DirectionMap,
}

impl Grid {
    /// m = X·Y, the number of points (rows of F), without overflow.
    pub fn rows(&self) -> u64 {
        u64::from(self.x) * u64::from(self.y)
    }

    /// n = Z·W, the number of directions (columns of F), without overflow.
    pub fn columns(&self) -> u64 {
        u64::from(self.z) * u64::from(self.w)
    }

    /// The Z×W direction grid with s×s sub-directions per cell.
    pub fn directions(&self, s: u32) -> DirectionGrid {
        DirectionGrid {
            z: self.z,
            w: self.w,
            s,
            map: self.map,
        }
    }
}

/// `X×Y points, Z×W directions` (`… directions on the reflected map` for a map other than the
/// seed's), as `info`, `compress` and the plan print a grid.
impl std::fmt::Display for Grid {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}×{} points, {}×{} directions",
            self.x, self.y, self.z, self.w
        )?;
        if self.map != DirectionMap::LatLong {
            write!(f, " on the {} map", self.map)?;
        }
        Ok(())
    }
}

/// How each direction of the grid is estimated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Sampling {
    /// Super-sampling: s×s sub-directions per direction, box-filtered.
    pub s: u32,
    /// Path-tracing samples per sub-direction (per point for a 1×1 direction grid).
    pub spp: u32,
}

/// The compression of one shape (seed §2.2).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Compression {
    /// PCA terms k per cluster and channel (0: a mean-only shape, in a compressed file).
    pub k: u32,
    /// Clusters η.
    pub clusters: u32,
}

/// Every setting of one shape.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ShapeSettings {
    /// X×Y points, Z×W directions.
    pub grid: Grid,
    /// s and spp.
    pub sampling: Sampling,
    /// k and η: planned (a plan, a raw bake) or used (a compressed file).
    pub compression: Compression,
}

impl ShapeSettings {
    /// The shape's direction grid with its super-sampling.
    pub fn directions(&self) -> DirectionGrid {
        self.grid.directions(self.sampling.s)
    }

    /// Every setting with its name, in the order x, y, z, w, s, k, clusters, spp.
    pub fn fields(&self) -> [(&'static str, u32); 8] {
        let (g, s, c) = (self.grid, self.sampling, self.compression);
        [
            ("x", g.x),
            ("y", g.y),
            ("z", g.z),
            ("w", g.w),
            ("s", s.s),
            ("k", c.k),
            ("clusters", c.clusters),
            ("spp", s.spp),
        ]
    }

    fn fields_mut(&mut self) -> [&mut u32; 8] {
        let (g, s, c) = (&mut self.grid, &mut self.sampling, &mut self.compression);
        [
            &mut g.x,
            &mut g.y,
            &mut g.z,
            &mut g.w,
            &mut s.s,
            &mut c.k,
            &mut c.clusters,
            &mut s.spp,
        ]
    }

    /// Sets every setting `overrides` fixes; returns them as `name=value`, in field order.
    pub fn apply(&mut self, overrides: &SettingsOverrides) -> Vec<String> {
        let mut set = Vec::new();
        for (slot, (name, value)) in self.fields_mut().into_iter().zip(overrides.fields()) {
            if let Some(value) = value {
                *slot = value;
                set.push(format!("{name}={value}"));
            }
        }
        if let Some(map) = overrides.map {
            self.grid.map = map;
            set.push(format!("map={map}"));
        }
        set
    }
}

/// The numeric keys glTF `extras.slf` may set: every number but `spp` (module docs); `map`
/// takes a map's name.
pub const EXTRAS_KEYS: [&str; 7] = ["x", "y", "z", "w", "s", "k", "clusters"];

/// Settings fixed by the scene (`extras.slf`) or the command line; `None` leaves the choice to
/// the planner. The `help` texts are the command line's, where every value applies to every
/// shape; the fields are declared in the order `--help` lists the flags (`--spp` first).
#[derive(clap::Args, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SettingsOverrides {
    /// spp: path samples per sub-direction.
    #[arg(
        long,
        help = "Path samples per sub-direction (per point for view-independent shapes)"
    )]
    pub spp: Option<u32>,
    /// X: spatial samples along texture u.
    #[arg(long, help = "Override X (spatial samples along U) for every shape")]
    pub x: Option<u32>,
    /// Y: spatial samples along texture v.
    #[arg(long, help = "Override Y (spatial samples along V)")]
    pub y: Option<u32>,
    /// Z: direction samples along the map's first coordinate.
    #[arg(
        long,
        help = "Override Z (direction samples along the map's first axis)"
    )]
    pub z: Option<u32>,
    /// W: direction samples along its second.
    #[arg(
        long,
        help = "Override W (direction samples along the map's second axis)"
    )]
    pub w: Option<u32>,
    /// The direction map of view-dependent shapes.
    #[arg(
        long,
        value_parser = parse_map,
        help = "Direction map of view-dependent shapes: latlong (the seed's), hemisphere \
                (opaque shapes), reflected (opaque shapes; about the mirror direction)"
    )]
    pub map: Option<DirectionMap>,
    /// s: s×s super-sampling per direction.
    #[arg(long, help = "Override s (s×s super-sampling per direction)")]
    pub s: Option<u32>,
    /// k: PCA terms.
    #[arg(long, help = "Override k (PCA terms, used by compression)")]
    pub k: Option<u32>,
    /// η: clusters.
    #[arg(long, help = "Override η (clusters, used by compression)")]
    pub clusters: Option<u32>,
}

impl SettingsOverrides {
    /// Every override with its name, in the order x, y, z, w, s, k, clusters, spp.
    pub fn fields(&self) -> [(&'static str, Option<u32>); 8] {
        [
            ("x", self.x),
            ("y", self.y),
            ("z", self.z),
            ("w", self.w),
            ("s", self.s),
            ("k", self.k),
            ("clusters", self.clusters),
            ("spp", self.spp),
        ]
    }

    /// The override named `name` (a name of [`SettingsOverrides::fields`]), to set it.
    pub fn field_mut(&mut self, name: &str) -> Option<&mut Option<u32>> {
        Some(match name {
            "x" => &mut self.x,
            "y" => &mut self.y,
            "z" => &mut self.z,
            "w" => &mut self.w,
            "s" => &mut self.s,
            "k" => &mut self.k,
            "clusters" => &mut self.clusters,
            "spp" => &mut self.spp,
            _ => return None,
        })
    }

    /// Each override of `self`, else `fallback`'s.
    pub fn or(mut self, fallback: SettingsOverrides) -> SettingsOverrides {
        for (name, value) in fallback.fields() {
            if let Some(slot) = self.field_mut(name) {
                *slot = slot.or(value);
            }
        }
        self.map = self.map.or(fallback.map);
        self
    }
}

/// A direction map by name, for `--map` (and `extras.slf.map`): the error lists the names.
pub fn parse_map(name: &str) -> Result<DirectionMap, String> {
    DirectionMap::from_name(name).ok_or_else(|| {
        let names: Vec<&str> = DirectionMap::ALL.iter().map(|m| m.name()).collect();
        format!(
            "unknown direction map {name:?} (one of {})",
            names.join(", ")
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings() -> ShapeSettings {
        ShapeSettings {
            grid: Grid {
                x: 1,
                y: 2,
                z: 3,
                w: 4,
                map: DirectionMap::LatLong,
            },
            sampling: Sampling { s: 5, spp: 8 },
            compression: Compression { k: 6, clusters: 7 },
        }
    }

    #[test]
    fn overrides_set_only_their_fields_and_list_them_in_field_order() {
        let mut s = settings();
        let o = SettingsOverrides {
            spp: Some(80),
            z: Some(30),
            ..Default::default()
        };
        assert_eq!(s.apply(&o), ["z=30", "spp=80"]);
        assert_eq!((s.grid.z, s.sampling.spp, s.grid.w), (30, 80, 4));
        let names: Vec<&str> = s.fields().iter().map(|(name, _)| *name).collect();
        let override_names: Vec<&str> = o.fields().iter().map(|(name, _)| *name).collect();
        assert_eq!(names, override_names);
    }

    #[test]
    fn every_field_is_reachable_by_name_and_or_prefers_self() {
        let mut a = SettingsOverrides::default();
        for (i, (name, _)) in SettingsOverrides::default().fields().iter().enumerate() {
            *a.field_mut(name).expect("a field") = Some(i as u32);
        }
        assert_eq!(
            a.fields().map(|(_, v)| v),
            std::array::from_fn(|i| Some(i as u32))
        );
        assert!(a.field_mut("eta").is_none());
        let b = SettingsOverrides {
            x: Some(9),
            ..Default::default()
        };
        let fallback = SettingsOverrides {
            x: Some(1),
            y: Some(2),
            ..Default::default()
        };
        assert_eq!((b.or(fallback).x, b.or(fallback).y), (Some(9), Some(2)));
        let mut c = b;
        assert!(EXTRAS_KEYS.iter().all(|key| c.field_mut(key).is_some()));
    }

    #[test]
    fn the_grid_counts_without_overflow() {
        let g = Grid {
            x: 1 << 16,
            y: 1 << 16,
            z: 8,
            w: 4,
            map: DirectionMap::Reflected,
        };
        assert_eq!((g.rows(), g.columns()), (1 << 32, 32));
        assert_eq!(
            settings().directions(),
            DirectionGrid {
                z: 3,
                w: 4,
                s: 5,
                map: DirectionMap::LatLong
            }
        );
        assert!(g
            .to_string()
            .ends_with("8×4 directions on the reflected map"));
    }
}
