//! Orthonormal frames around a normal (Duff et al. 2017, "Building an Orthonormal Basis,
//! Revisited": branchless, no precision loss near −Z).

use glam::Vec3;

/// An orthonormal basis (tangent, bitangent, normal), right-handed.
#[derive(Clone, Copy, Debug)]
pub struct Frame {
    pub t: Vec3,
    pub b: Vec3,
    pub n: Vec3,
}

impl Frame {
    /// A frame whose third axis is the unit vector `n`.
    pub fn from_normal(n: Vec3) -> Self {
        let sign = 1.0f32.copysign(n.z);
        let a = -1.0 / (sign + n.z);
        let b = n.x * n.y * a;
        let t = Vec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x);
        let bt = Vec3::new(b, sign + n.y * n.y * a, -n.y);
        Self { t, b: bt, n }
    }

    /// World → local (x along t, y along b, z along n).
    pub fn to_local(&self, v: Vec3) -> Vec3 {
        Vec3::new(v.dot(self.t), v.dot(self.b), v.dot(self.n))
    }

    /// Local → world.
    pub fn to_world(&self, v: Vec3) -> Vec3 {
        self.t * v.x + self.b * v.y + self.n * v.z
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_are_orthonormal_and_round_trip() {
        for i in 0..500 {
            let t = i as f32 * 0.377;
            let n = Vec3::new(t.sin(), (2.3 * t).cos(), (0.7 * t).sin() - 0.999).normalize();
            let f = Frame::from_normal(n);
            for (a, b) in [(f.t, f.b), (f.b, f.n), (f.t, f.n)] {
                assert!(a.dot(b).abs() < 1e-5);
            }
            assert!((f.t.cross(f.b) - f.n).length() < 1e-5, "right-handed");
            let v = Vec3::new(0.3, -0.2, 0.9);
            assert!((f.to_world(f.to_local(v)) - v).length() < 1e-5);
        }
    }
}
