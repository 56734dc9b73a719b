//! Spatial (6D) vectors and inertias, all in world axes about the world origin: a motion vector is
//! (angular velocity, velocity of the body-fixed point at the origin), a force vector is (torque
//! about the origin, force). Keeping one frame for everything makes the tree recursions free of
//! frame changes; f64 keeps the lever arms of a robot tens of metres from the origin harmless.

use nalgebra::{Matrix3, Vector3};

/// A spatial motion or force vector.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SV {
    pub w: Vector3<f64>,
    pub v: Vector3<f64>,
}

impl SV {
    pub const ZERO: SV = SV { w: Vector3::new(0.0, 0.0, 0.0), v: Vector3::new(0.0, 0.0, 0.0) };
    #[inline]
    pub fn new(w: Vector3<f64>, v: Vector3<f64>) -> Self {
        SV { w, v }
    }
    /// Motion cross motion: d/dt of a motion vector fixed in a body moving with twist `self`.
    #[inline]
    pub fn cross_motion(&self, m: &SV) -> SV {
        SV { w: self.w.cross(&m.w), v: self.w.cross(&m.v) + self.v.cross(&m.w) }
    }
    /// Motion cross force.
    #[inline]
    pub fn cross_force(&self, f: &SV) -> SV {
        SV { w: self.w.cross(&f.w) + self.v.cross(&f.v), v: self.w.cross(&f.v) }
    }
    /// Power pairing of a motion and a force vector.
    #[inline]
    pub fn dot(&self, f: &SV) -> f64 {
        self.w.dot(&f.w) + self.v.dot(&f.v)
    }
    #[inline]
    pub fn scale(&self, s: f64) -> SV {
        SV { w: self.w * s, v: self.v * s }
    }
    /// Velocity of the body-fixed point `p` for this twist.
    #[inline]
    pub fn point_velocity(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.v + self.w.cross(p)
    }
}

impl std::ops::Add for SV {
    type Output = SV;
    #[inline]
    fn add(self, o: SV) -> SV {
        SV { w: self.w + o.w, v: self.v + o.v }
    }
}
impl std::ops::AddAssign for SV {
    #[inline]
    fn add_assign(&mut self, o: SV) {
        self.w += o.w;
        self.v += o.v;
    }
}
impl std::ops::Sub for SV {
    type Output = SV;
    #[inline]
    fn sub(self, o: SV) -> SV {
        SV { w: self.w - o.w, v: self.v - o.v }
    }
}

/// Rigid-body inertia about the world origin: mass, first moment `h = m c`, rotational inertia
/// `io` about the origin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpatialInertia {
    pub m: f64,
    pub h: Vector3<f64>,
    pub io: Matrix3<f64>,
}

impl Default for SpatialInertia {
    fn default() -> Self {
        SpatialInertia { m: 0.0, h: Vector3::zeros(), io: Matrix3::zeros() }
    }
}

impl SpatialInertia {
    /// From mass, world com and rotational inertia about the com in world axes.
    #[inline]
    pub fn from_com(m: f64, c: &Vector3<f64>, ic: &Matrix3<f64>) -> Self {
        let cc = c.dot(c);
        let io = ic + m * (Matrix3::identity() * cc - c * c.transpose());
        SpatialInertia { m, h: c * m, io }
    }
    /// Momentum of a body moving with twist `t`.
    #[inline]
    pub fn mul(&self, t: &SV) -> SV {
        SV { w: self.io * t.w + self.h.cross(&t.v), v: t.v * self.m - self.h.cross(&t.w) }
    }
    #[inline]
    pub fn add_assign(&mut self, o: &SpatialInertia) {
        self.m += o.m;
        self.h += o.h;
        self.io += o.io;
    }
}
