//! Cameras as renderers use them: choosing one (`--camera N`, the first, or a default that
//! frames the scene) and primary rays. glTF cameras look down their −Z with +Y up.

use super::bvh::Ray;
use super::{Camera, Scene};
use anyhow::{bail, Result};
use glam::{Mat4, Vec2, Vec3};

impl Scene {
    /// The bounding box (min, max corner) of every vertex, `None` for a scene without vertices.
    /// The renderers and the viewer size their defaults (camera distance, speed, the probe's
    /// ε, the light sampler's sphere) from it.
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        let mut lo = Vec3::splat(f32::INFINITY);
        let mut hi = Vec3::splat(f32::NEG_INFINITY);
        for p in self.shapes.iter().flat_map(|s| &s.positions) {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        (lo.x <= hi.x).then_some((lo, hi))
    }

    /// Camera `index` (`--camera N`), else the first glTF camera, else one looking at the
    /// scene's bounding box along −Z from in front of it with a 45° field of view.
    pub fn camera_or_default(&self, index: Option<usize>) -> Result<Camera> {
        match index {
            Some(i) if i < self.cameras.len() => Ok(self.cameras[i].clone()),
            Some(i) => bail!(
                "scene {:?} has {} camera(s); --camera {i} does not exist",
                self.name,
                self.cameras.len()
            ),
            None => Ok(self
                .cameras
                .first()
                .cloned()
                .unwrap_or_else(|| self.framing_camera())),
        }
    }

    fn framing_camera(&self) -> Camera {
        let (lo, hi) = self.bounds().unwrap_or((Vec3::splat(-1.0), Vec3::ONE));
        let center = (lo + hi) * 0.5;
        let radius = ((hi - lo).length() * 0.5).max(1e-3);
        let yfov = 45f32.to_radians();
        let distance = radius / (0.5 * yfov).sin();
        let eye = center + Vec3::Z * distance;
        // Looking down −Z with +Y up: the camera frame equals the world frame, moved to `eye`.
        Camera {
            name: "default".into(),
            world_from_camera: Mat4::from_translation(eye),
            yfov,
            aspect: None,
            znear: distance * 1e-3,
            zfar: Some(distance + 2.0 * radius),
        }
    }
}

impl Camera {
    /// The primary ray through `film` ∈ \[0,1\]² (x right, y down) of an image with aspect
    /// `aspect` (width / height).
    pub fn ray(&self, film: Vec2, aspect: f32) -> Ray {
        let tan = (0.5 * self.yfov).tan();
        let local = Vec3::new(
            (2.0 * film.x - 1.0) * tan * aspect,
            (1.0 - 2.0 * film.y) * tan,
            -1.0,
        );
        Ray {
            origin: self.world_from_camera.transform_point3(Vec3::ZERO),
            dir: self.world_from_camera.transform_vector3(local).normalize(),
        }
    }

    /// The image aspect: from `--width/--height` when given, else the camera's, else 1
    /// (DESIGN §5).
    pub fn aspect_for(&self, size: Option<(u32, u32)>) -> f32 {
        match size {
            Some((w, h)) if h > 0 => w as f32 / h as f32,
            _ => self.aspect.unwrap_or(1.0),
        }
    }
}
