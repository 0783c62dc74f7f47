//! The free camera: a position, a yaw and a pitch (no roll), moved by WASD-style axes in its
//! own frame and turned by mouse motion. Pure math, so it is unit tested without a window.
//!
//! Conventions follow glTF cameras (look down −Z, +Y up): yaw 0 and pitch 0 look along −Z;
//! yaw turns right (towards +X), pitch up (towards +Y). The forward vector is
//! `(sin yaw · cos pitch, sin pitch, −cos yaw · cos pitch)`. Pitch stays within ±89° so the
//! frame never degenerates; a starting camera's roll is dropped. Tested in `tests/viewer.rs`.

use crate::scene::Camera;
use glam::{Mat4, Vec3, Vec4};

/// The steepest pitch the controller allows, in radians (89°).
pub const MAX_PITCH: f32 = 89.0 * std::f32::consts::PI / 180.0;
/// The factor one speed step (wheel notch or +/− with shift) multiplies the speed by.
pub const SPEED_STEP: f32 = 1.25;

/// What the held keys ask for, each axis in [−1, 1].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MoveInput {
    /// +1 forward (W), −1 back (S).
    pub forward: f32,
    /// +1 right (D), −1 left (A).
    pub right: f32,
    /// +1 up (E / space), −1 down (Q / C); along world +Y.
    pub up: f32,
}

/// A camera moved by the viewer's controls.
#[derive(Clone, Debug, PartialEq)]
pub struct FreeCamera {
    pub position: Vec3,
    /// Radians; 0 looks along −Z, positive turns towards +X.
    pub yaw: f32,
    /// Radians in [−MAX_PITCH, MAX_PITCH]; positive looks up.
    pub pitch: f32,
    /// Movement speed in scene units per second.
    pub speed: f32,
    /// Radians of turn per pixel of mouse motion. Default 0.003.
    pub sensitivity: f32,
    /// Kept from the starting camera: vertical field of view (radians), clip planes.
    pub yfov: f32,
    pub znear: f32,
    pub zfar: Option<f32>,
}

impl FreeCamera {
    /// Starts at `camera`'s position and view direction. `scene_radius` (half the scene's
    /// bounding-box diagonal) sets the speed: the scene is crossed in about four seconds.
    pub fn from_camera(camera: &Camera, scene_radius: f32) -> Self {
        let position = camera.world_from_camera.transform_point3(Vec3::ZERO);
        let forward = camera
            .world_from_camera
            .transform_vector3(Vec3::NEG_Z)
            .try_normalize()
            .unwrap_or(Vec3::NEG_Z);
        let pitch = forward
            .y
            .clamp(-1.0, 1.0)
            .asin()
            .clamp(-MAX_PITCH, MAX_PITCH);
        let yaw = forward.x.atan2(-forward.z);
        Self {
            position,
            yaw,
            pitch,
            speed: (scene_radius * 0.5).max(1e-3),
            sensitivity: 0.003,
            yfov: camera.yfov,
            znear: camera.znear,
            zfar: camera.zfar,
        }
    }

    /// The unit view direction.
    pub fn forward(&self) -> Vec3 {
        let (sy, cy) = self.yaw.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        Vec3::new(sy * cp, sp, -cy * cp)
    }

    /// The unit right vector (horizontal).
    pub fn right(&self) -> Vec3 {
        let (sy, cy) = self.yaw.sin_cos();
        Vec3::new(cy, 0.0, sy)
    }

    /// The unit up vector of the camera frame (`right × forward`).
    pub fn up(&self) -> Vec3 {
        self.right().cross(self.forward())
    }

    /// Moves for `seconds` along `input` (forward/right in the view frame, up along world
    /// +Y), at `speed`; the combined direction is normalised so diagonals are not faster.
    pub fn advance(&mut self, input: MoveInput, seconds: f32) {
        let direction =
            self.forward() * input.forward + self.right() * input.right + Vec3::Y * input.up;
        if let Some(direction) = direction.try_normalize() {
            self.position += direction * self.speed * seconds;
        }
    }

    /// Turns by a mouse motion of `(dx, dy)` pixels (y down, as windows report it).
    pub fn look(&mut self, dx: f32, dy: f32) {
        self.yaw = (self.yaw + dx * self.sensitivity).rem_euclid(std::f32::consts::TAU);
        self.pitch = (self.pitch - dy * self.sensitivity).clamp(-MAX_PITCH, MAX_PITCH);
    }

    /// Multiplies the speed by [`SPEED_STEP`]^`steps` (negative slows down), kept within
    /// [1e-4, 1e4].
    pub fn change_speed(&mut self, steps: f32) {
        self.speed = (self.speed * SPEED_STEP.powf(steps)).clamp(1e-4, 1e4);
    }

    /// The scene camera at this pose (rigid camera → world: right, up, −forward, position).
    pub fn camera(&self) -> Camera {
        let (right, up, forward) = (self.right(), self.up(), self.forward());
        Camera {
            name: "viewer".into(),
            world_from_camera: Mat4::from_cols(
                right.extend(0.0),
                up.extend(0.0),
                (-forward).extend(0.0),
                Vec4::new(self.position.x, self.position.y, self.position.z, 1.0),
            ),
            yfov: self.yfov,
            aspect: None,
            znear: self.znear,
            zfar: self.zfar,
        }
    }

    /// Frame `index` of `count` of the headless camera path: a sway of ±20° in yaw around the
    /// start with a gentle dolly in and out of a quarter of a second's travel. Frame 0 is the
    /// start itself.
    pub fn path_frame(&self, index: usize, count: usize) -> FreeCamera {
        let phase = std::f32::consts::TAU * index as f32 / count.max(1) as f32;
        let mut camera = self.clone();
        camera.yaw += 20f32.to_radians() * phase.sin();
        camera.position += self.forward() * self.speed * 0.25 * (1.0 - phase.cos());
        camera
    }
}
