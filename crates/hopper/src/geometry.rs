//! The wedge hopper of the paper's figure 4(a), in SI units: the orifice plane is y = 0 with
//! the orifice at |x| < D0/2, the sidewalls rise at ±θw from the orifice edges, the glass
//! walls are z = 0 and z = B, and polar coordinates (r, θ) are taken about the wedge's
//! virtual apex at y = −D0 / (2 tan θw).

use dem::{Vec3, Wall};

use crate::spec::CaseSpec;

/// Index of each wall in the system's wall list.
pub const WALL_LEFT: usize = 0;
pub const WALL_RIGHT: usize = 1;
pub const WALL_FLOOR: usize = 2;
pub const WALL_FRONT: usize = 3;
pub const WALL_BACK: usize = 4;

#[derive(Clone, Copy, Debug)]
pub struct Geometry {
    pub d0: f64,
    pub b: f64,
    pub theta_w: f64,
    pub height: f64,
    pub exit_depth: f64,
    pub front_back_walls: bool,
}

impl Geometry {
    pub fn from_spec(s: &CaseSpec) -> Self {
        Geometry {
            d0: s.d0_cm * 1e-2,
            b: s.b_cm * 1e-2,
            theta_w: s.theta_w_deg.to_radians(),
            height: s.height_cm * 1e-2,
            exit_depth: s.exit_depth_cm * 1e-2,
            front_back_walls: s.front_back_walls,
        }
    }

    /// Half-width of the hopper at height y above the orifice.
    pub fn half_width(&self, y: f64) -> f64 {
        0.5 * self.d0 + y * self.theta_w.tan()
    }

    /// y of the virtual apex (below the orifice).
    pub fn y_apex(&self) -> f64 {
        -0.5 * self.d0 / self.theta_w.tan()
    }

    /// r of the orifice edge, D0 / (2 sin θw).
    pub fn r_edge(&self) -> f64 {
        0.5 * self.d0 / self.theta_w.sin()
    }

    /// (r, θ) about the apex, θ = atan(|x| / (y − y_apex)) as eq 2.5's θ_i.
    pub fn polar(&self, x: f64, y: f64) -> (f64, f64) {
        let yy = y - self.y_apex();
        ((x * x + yy * yy).sqrt(), x.abs().atan2(yy))
    }

    /// Walls in the order of the `WALL_*` constants. The floor starts closed.
    pub fn walls(&self, mu_w: f64, mu_g: f64, mu_floor: f64) -> Vec<Wall> {
        let (s, c) = self.theta_w.sin_cos();
        let mut w = vec![
            Wall::half_plane_z([-0.5 * self.d0, 0.0], [-s, c], mu_w),
            Wall::half_plane_z([0.5 * self.d0, 0.0], [s, c], mu_w),
            Wall::plane(Vec3::zeros(), Vec3::y(), mu_floor),
        ];
        if self.front_back_walls {
            w.push(Wall::plane(Vec3::zeros(), Vec3::z(), mu_g));
            w.push(Wall::plane(Vec3::new(0.0, 0.0, self.b), -Vec3::z(), mu_g));
        }
        w
    }

    /// Whether a sphere of radius r at (x, y) lies inside the hopper, `margin` away from the
    /// sidewalls and above the floor.
    pub fn inside(&self, x: f64, y: f64, r: f64, margin: f64) -> bool {
        if y < r + margin {
            return false;
        }
        // Distance from the sidewall line through the orifice edge, measured along its normal.
        let (s, c) = self.theta_w.sin_cos();
        let dist = (self.half_width(y) - x.abs()) * c;
        let _ = s;
        dist >= r + margin
    }
}
