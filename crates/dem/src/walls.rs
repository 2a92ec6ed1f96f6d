//! Static walls: infinite planes and half-planes extruded along z (the hopper's finite
//! sidewalls, whose lower edge is the orifice corner).

use serde::{Deserialize, Serialize};

use crate::Vec3;

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "shape", rename_all = "snake_case")]
pub enum WallShape {
    /// The plane through `point` with unit `normal`; contact from either side.
    Plane { point: Vec3, normal: Vec3 },
    /// The half-plane {origin + t·dir + z·ẑ : t ≥ 0}, with `origin` and unit `dir` in the
    /// x–y plane. A particle below its end touches the edge (a line along z), so the orifice
    /// edge is a corner a particle can roll over.
    HalfPlaneZ { origin: [f64; 2], dir: [f64; 2] },
}

/// A wall with its own friction coefficient. Disabled walls exert no force and lose their
/// contact history (a floor that is opened).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Wall {
    pub shape: WallShape,
    pub mu: f64,
    pub enabled: bool,
}

impl Wall {
    pub fn plane(point: Vec3, normal: Vec3, mu: f64) -> Self {
        Self {
            shape: WallShape::Plane {
                point,
                normal: normal.normalize(),
            },
            mu,
            enabled: true,
        }
    }

    pub fn half_plane_z(origin: [f64; 2], dir: [f64; 2], mu: f64) -> Self {
        let n = (dir[0] * dir[0] + dir[1] * dir[1]).sqrt();
        Self {
            shape: WallShape::HalfPlaneZ {
                origin,
                dir: [dir[0] / n, dir[1] / n],
            },
            mu,
            enabled: true,
        }
    }

    /// Like [`Wall::separation`], but returns `None` cheaply, without a square root, when the
    /// centre is `r` or farther from the wall.
    #[inline(always)]
    pub(crate) fn separation_within(&self, p: &Vec3, r: f64) -> Option<(f64, Vec3)> {
        match self.shape {
            WallShape::Plane { point, normal } => {
                let d = (p - point).dot(&normal);
                if d.abs() >= r {
                    None
                } else if d >= 0.0 {
                    Some((d, normal))
                } else {
                    Some((-d, -normal))
                }
            }
            WallShape::HalfPlaneZ { origin, dir } => {
                let wx = p.x - origin[0];
                let wy = p.y - origin[1];
                let t = wx * dir[0] + wy * dir[1];
                if t >= 0.0 {
                    // Beside the face: distance along the face normal.
                    let cross = wx * dir[1] - wy * dir[0];
                    if cross.abs() >= r {
                        return None;
                    }
                    let s = cross.signum();
                    Some((cross.abs(), Vec3::new(s * dir[1], -s * dir[0], 0.0)))
                } else {
                    let d2 = wx * wx + wy * wy;
                    if d2 >= r * r || d2 == 0.0 {
                        return None;
                    }
                    let dist = d2.sqrt();
                    Some((dist, Vec3::new(wx / dist, wy / dist, 0.0)))
                }
            }
        }
    }

    /// Distance and unit normal (pointing from the wall to the particle centre) of the
    /// nearest wall point to `p`. Returns `None` when `p` lies exactly on the wall.
    #[inline(always)]
    pub(crate) fn separation(&self, p: &Vec3) -> Option<(f64, Vec3)> {
        self.separation_within(p, f64::INFINITY)
    }
}
