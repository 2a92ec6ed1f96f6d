//! Physics of the contact law and the integrator, against closed-form results.
#![allow(clippy::unwrap_used)]

use dem::*;

const R: f64 = 0.93e-3;
const RHO: f64 = 2470.0;

fn mass(r: f64) -> f64 {
    RHO * 4.0 / 3.0 * std::f64::consts::PI * r * r * r
}

fn law(e: f64, tc: f64) -> ContactLaw {
    ContactLaw::from_restitution(e, tc, 0.5 * mass(R)).unwrap()
}

fn config(law: ContactLaw, dt: f64, mu: f64, gravity: f64) -> SystemConfig {
    SystemConfig {
        law,
        friction: Friction {
            particle: mu,
            fixed: mu,
        },
        rolling: RollingModel::None,
        adhesion: Adhesion::default(),
        gravity: Vec3::new(0.0, -gravity, 0.0),
        dt,
        skin: 0.3 * 2.0 * R,
        domain: Domain::default(),
        threads: 1,
        sort_every: 10,
        flux_plane: None,
    }
}

/// Runs a head-on collision and returns (restitution, contact duration).
fn collide(mut sys: System, v0: f64, wall: bool) -> (f64, f64) {
    let dt = sys.config().dt;
    let (mut t_first, mut t_last) = (None, 0.0);
    let gap = |s: &System| {
        if wall {
            s.p.pos[0].y - R
        } else {
            (s.p.pos[0] - s.p.pos[1]).norm() - 2.0 * R
        }
    };
    for step in 0..200_000 {
        sys.step();
        let t = (step + 1) as f64 * dt;
        if gap(&sys) < 0.0 {
            t_first.get_or_insert(t);
            t_last = t;
        } else if t_first.is_some() {
            break;
        }
    }
    let v_after = if wall {
        sys.p.vel[0].y
    } else {
        (sys.p.vel[0] - sys.p.vel[1]).x
    };
    // Overlap starts and ends between steps: count the contact from the first to one past
    // the last step in overlap, centred, which is exact to O(dt).
    let duration = t_last - t_first.unwrap() + dt;
    (v_after.abs() / v0, duration)
}

#[test]
fn head_on_pair_restitution_and_duration() {
    let (e, tc) = (0.9, 5e-4);
    let l = law(e, tc);
    let mut p = Particles::default();
    p.push_sphere(Vec3::new(-R - 1e-5, 0.0, 0.0), R, RHO);
    p.push_sphere(Vec3::new(R + 1e-5, 0.0, 0.0), R, RHO);
    p.vel[0].x = 0.1;
    p.vel[1].x = -0.1;
    let sys = System::new(p, vec![], config(l, tc / 1000.0, 0.4, 0.0)).unwrap();
    let (e_meas, t_meas) = collide(sys, 0.2, false);
    assert!(
        (e_meas / e - 1.0).abs() < 0.01,
        "restitution {e_meas} vs {e}"
    );
    let tc_analytic = collision_time(l.kn, l.gamma_n, 0.5 * mass(R));
    assert!((tc_analytic / tc - 1.0).abs() < 1e-12);
    assert!(
        (t_meas / tc - 1.0).abs() < 0.02,
        "duration {t_meas} vs {tc}"
    );
}

#[test]
fn head_on_wall_restitution_and_duration() {
    // The wall uses the same kn and γn with m_eff = m (LAMMPS fix wall/gran), so its
    // collision time and restitution follow from the same closed forms with m_eff = m.
    let l = law(0.9, 5e-4);
    let m = mass(R);
    let tc_wall = collision_time(l.kn, l.gamma_n, m);
    let e_wall = (-0.5 * l.gamma_n * tc_wall).exp();
    let mut p = Particles::default();
    p.push_sphere(Vec3::new(0.0, R + 1e-5, 0.0), R, RHO);
    p.vel[0].y = -0.2;
    let floor = Wall::plane(Vec3::zeros(), Vec3::y(), 0.4);
    let sys = System::new(p, vec![floor], config(l, tc_wall / 1000.0, 0.4, 0.0)).unwrap();
    let (e_meas, t_meas) = collide(sys, 0.2, true);
    assert!(
        (e_meas / e_wall - 1.0).abs() < 0.01,
        "restitution {e_meas} vs {e_wall}"
    );
    assert!(
        (t_meas / tc_wall - 1.0).abs() < 0.02,
        "duration {t_meas} vs {tc_wall}"
    );
}

#[test]
fn sliding_sphere_decelerates_at_mu_g_and_rolls_at_five_sevenths() {
    let (mu, g, v0) = (0.3, 9.81, 0.2);
    let l = law(0.9, 5e-4);
    let m = mass(R);
    let dt = 5e-4 / 50.0;
    let mut p = Particles::default();
    // Start at the static overlap so the normal force is m g from the first step.
    p.push_sphere(Vec3::new(0.0, R - m * g / l.kn, 0.0), R, RHO);
    p.vel[0].x = v0;
    let floor = Wall::plane(Vec3::zeros(), Vec3::y(), mu);
    let mut sys = System::new(p, vec![floor], config(l, dt, 0.3, g)).unwrap();
    let t_slip = 2.0 * v0 / (7.0 * mu * g);
    // Deceleration over the middle of the sliding phase.
    let (ta, tb) = (0.2 * t_slip, 0.8 * t_slip);
    let mut va = None;
    let mut vb = None;
    let steps = (3.0 * t_slip / dt) as u64;
    for s in 0..steps {
        sys.step();
        let t = (s + 1) as f64 * dt;
        if va.is_none() && t >= ta {
            va = Some((t, sys.p.vel[0].x));
        }
        if vb.is_none() && t >= tb {
            vb = Some((t, sys.p.vel[0].x));
        }
    }
    let ((t1, v1), (t2, v2)) = (va.unwrap(), vb.unwrap());
    let decel = (v1 - v2) / (t2 - t1);
    assert!(
        (decel / (mu * g) - 1.0).abs() < 0.01,
        "deceleration {decel} vs {}",
        mu * g
    );
    let v_end = sys.p.vel[0].x;
    assert!(
        (v_end / (5.0 / 7.0 * v0) - 1.0).abs() < 0.01,
        "final speed {v_end}"
    );
    // And it rolls: surface speed at the contact is ~0.
    let slip = v_end + R * sys.p.omega[0].z;
    assert!(slip.abs() < 1e-3 * v0, "still slipping at {slip}");
}

#[test]
fn resting_sphere_settles_to_mg_over_kn() {
    let l = law(0.9, 5e-4);
    let g = 9.81;
    let mut p = Particles::default();
    p.push_sphere(Vec3::new(0.0, R, 0.0), R, RHO);
    let floor = Wall::plane(Vec3::zeros(), Vec3::y(), 0.4);
    let mut sys = System::new(p, vec![floor], config(l, 1e-5, 0.4, g)).unwrap();
    sys.run(20_000);
    let overlap = R - sys.p.pos[0].y;
    let expect = mass(R) * g / l.kn;
    assert!(
        (overlap / expect - 1.0).abs() < 1e-3,
        "overlap {overlap} vs {expect}"
    );
}

/// A closed box of frictionless, undamped spheres conserves kinetic plus spring energy.
#[test]
fn undamped_frictionless_box_conserves_energy() {
    let tc = 5e-4;
    let mut l = law(0.9, tc);
    l.gamma_n = 0.0;
    l.gamma_t = 0.0;
    let side = 0.02;
    let mut walls = Vec::new();
    for a in 0..3 {
        let mut nrm = Vec3::zeros();
        nrm[a] = 1.0;
        walls.push(Wall::plane(Vec3::zeros(), nrm, 0.0));
        walls.push(Wall::plane(nrm * side, -nrm, 0.0));
    }
    let mut p = Particles::default();
    let mut seed = 12345u64;
    let mut rnd = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let spacing = 2.4 * R;
    let n_side = (side / spacing) as usize;
    for ix in 0..n_side {
        for iy in 0..n_side {
            for iz in 0..n_side {
                let c = Vec3::new(ix as f64 + 0.5, iy as f64 + 0.5, iz as f64 + 0.5) * spacing;
                let r = R * (0.9 + 0.2 * rnd());
                let k = p.push_sphere(c, r, RHO) as usize;
                p.vel[k] = Vec3::new(rnd() - 0.5, rnd() - 0.5, rnd() - 0.5) * 0.4;
            }
        }
    }
    let mut cfg = config(l, tc / 50.0, 0.0, 0.0);
    cfg.threads = 2;
    let mut sys = System::new(p, walls, cfg).unwrap();
    let e0 = sys.kinetic_energy() + sys.normal_spring_energy();
    let mut worst: f64 = 0.0;
    for _ in 0..100 {
        sys.run(100);
        let e = sys.kinetic_energy() + sys.normal_spring_energy();
        worst = worst.max((e / e0 - 1.0).abs());
    }
    assert!(sys.stats.steps == 10_000);
    assert!(
        sys.stats.rebuilds > 5,
        "the lists were rebuilt: {}",
        sys.stats.rebuilds
    );
    assert!(worst < 1e-4, "relative energy drift {worst}");
}

fn falling_pile(threads: usize, rolling: RollingModel, sort_every: u32) -> System {
    let mut sys = pile(threads, rolling, sort_every);
    sys.run(3000);
    sys
}

/// Spheres on a jittered lattice above a floor in a box, not yet stepped.
fn pile(threads: usize, rolling: RollingModel, sort_every: u32) -> System {
    pile_in(threads, rolling, sort_every, false)
}

/// [`pile`], or with `periodic` the box periodic in z instead of walled there and the
/// spheres moving sideways (so that pairs meet through the boundary).
fn pile_in(threads: usize, rolling: RollingModel, sort_every: u32, periodic: bool) -> System {
    let l = law(0.9, 5e-4);
    let side = 0.015;
    let mut walls = vec![Wall::plane(Vec3::zeros(), Vec3::y(), 0.5)];
    let walled: &[usize] = if periodic { &[0] } else { &[0, 2] };
    for &a in walled {
        let mut nrm = Vec3::zeros();
        nrm[a] = 1.0;
        walls.push(Wall::plane(Vec3::zeros(), nrm, 0.3));
        walls.push(Wall::plane(nrm * side, -nrm, 0.3));
    }
    let mut p = Particles::default();
    let spacing = 2.3 * R;
    let n = (side / spacing) as usize;
    for iy in 0..12 {
        for ix in 0..n {
            for iz in 0..n {
                let jitter = ((ix * 7 + iy * 13 + iz * 29) % 11) as f64 / 11.0 - 0.5;
                let z = if periodic {
                    (iz as f64 + 0.5) * (side / n as f64)
                } else {
                    (iz as f64 + 0.5) * spacing - 0.1 * R * jitter
                };
                let c = Vec3::new(
                    (ix as f64 + 0.5) * spacing + 0.1 * R * jitter,
                    (iy as f64 + 0.5) * spacing + R,
                    z,
                );
                p.push_sphere(c, R * (1.0 + 0.1 * jitter), RHO);
                if periodic {
                    let k = p.len() - 1;
                    p.vel[k] = Vec3::new(0.1 * jitter, 0.0, 0.3 * jitter);
                }
            }
        }
    }
    let mut cfg = config(l, 1e-5, 0.5, 9.81);
    cfg.threads = threads;
    cfg.rolling = rolling;
    cfg.sort_every = sort_every;
    if periodic {
        cfg.domain.periodic_z = Some((0.0, side));
    }
    System::new(p, walls, cfg).unwrap()
}

fn by_id(sys: &System) -> Vec<(u32, [f64; 9])> {
    let p = &sys.p;
    let mut v: Vec<_> = (0..p.len())
        .map(|i| {
            let (x, v, w) = (p.pos[i], p.vel[i], p.omega[i]);
            (p.id[i], [x.x, x.y, x.z, v.x, v.y, v.z, w.x, w.y, w.z])
        })
        .collect();
    v.sort_by_key(|e| e.0);
    v
}

/// Rolling models that take each kernel: the batched plain one and the one with the
/// extensions (here rolling).
fn both_kernels() -> [RollingModel; 2] {
    [
        RollingModel::None,
        RollingModel::Epsd {
            mu_r: 0.1,
            eta_r: 0.3,
        },
    ]
}

/// Both kernels give the same bits on one, two and three threads (three: home runs that do
/// not halve the particles).
#[test]
fn bit_identical_on_one_and_two_threads() {
    for rolling in both_kernels() {
        let a = falling_pile(1, rolling, 5);
        assert!(a.p.len() > 500);
        assert!(a.stats.sorts > 1, "the run reordered particles");
        for threads in [2, 3] {
            let b = falling_pile(threads, rolling, 5);
            assert_eq!(by_id(&a), by_id(&b), "{rolling:?}, {threads} threads");
        }
    }
}

/// `run(n)` makes the second half kick of a step and the first of the next in one pass; that
/// must be the same arithmetic as n separate steps, to the bit, with and without extensions.
#[test]
fn one_call_of_many_steps_equals_as_many_single_steps() {
    for rolling in both_kernels() {
        let a = falling_pile(1, rolling, 5);
        let mut b = pile(1, rolling, 5);
        for _ in 0..3000 {
            b.step();
        }
        assert!(a.stats.rebuilds > 10, "the lists were rebuilt on the way");
        assert_eq!(a.stats.rebuilds, b.stats.rebuilds);
        assert_eq!(by_id(&a), by_id(&b), "{rolling:?}");
    }
}

/// Reordering particles permutes the history with them: a run that sorts often and one that
/// never sorts follow the same trajectory (to round-off, since sums run in another order).
#[test]
fn history_survives_reordering() {
    let a = falling_pile(2, RollingModel::None, 1);
    let b = falling_pile(2, RollingModel::None, 0);
    assert!(a.stats.sorts >= a.stats.rebuilds - 1 && b.stats.sorts == 0);
    let (ta, tb) = (by_id(&a), by_id(&b));
    let mut worst: f64 = 0.0;
    for (x, y) in ta.iter().zip(&tb) {
        for k in 0..3 {
            worst = worst.max((x.1[k] - y.1[k]).abs());
        }
    }
    // Chaotic granular dynamics amplify round-off, but over 3000 steps positions must agree
    // to far below a diameter; lost history would change the pile at the scale of overlaps.
    assert!(worst < 1e-3 * R, "positions differ by {worst} m");
}

/// Rolling resistance: a ball rolling on a plane with a resisting torque μr R m g decelerates
/// at (5/7) μr g (from m a = f and I α = f R − μr R m g with rolling, α = a/R).
#[test]
fn rolling_resistance_decelerates_at_five_sevenths_mu_r_g() {
    for model in [
        RollingModel::ConstantTorque { mu_r: 0.1 },
        RollingModel::Epsd {
            mu_r: 0.1,
            eta_r: 0.3,
        },
    ] {
        let (g, v0, mu_r) = (9.81, 0.2, 0.1);
        let l = law(0.9, 5e-4);
        let m = mass(R);
        let dt = 1e-5;
        let mut p = Particles::default();
        p.push_sphere(Vec3::new(0.0, R - m * g / l.kn, 0.0), R, RHO);
        p.vel[0].x = v0;
        p.omega[0].z = -v0 / R;
        let floor = Wall::plane(Vec3::zeros(), Vec3::y(), 0.5);
        let mut cfg = config(l, dt, 0.5, g);
        cfg.rolling = model;
        let mut sys = System::new(p, vec![floor], cfg).unwrap();
        sys.run(2000);
        let (t1, v1) = (sys.time(), sys.p.vel[0].x);
        sys.run(8000);
        let (t2, v2) = (sys.time(), sys.p.vel[0].x);
        let decel = (v1 - v2) / (t2 - t1);
        let expect = 5.0 / 7.0 * mu_r * g;
        assert!(
            (decel / expect - 1.0).abs() < 0.02,
            "{model:?}: {decel} vs {expect}"
        );
        // Once stopped it stays stopped (no chatter).
        sys.run(40_000);
        assert!(
            sys.p.vel[0].x.abs() < 1e-4,
            "{model:?}: creeps at {}",
            sys.p.vel[0].x
        );
    }
}

/// Adhesion: a sphere on a plane sinks to (m g + F_adh)/kn and stays stuck upside down.
#[test]
fn adhesion_adds_pull_off_force() {
    let l = law(0.9, 5e-4);
    let m = mass(R);
    let g = 9.81;
    let adhesion = Adhesion {
        surface_energy_j_m2: 0.05,
    };
    let f_adh = adhesion.pull_off_force(R);
    assert!(
        f_adh > 2.0 * m * g,
        "test needs adhesion stronger than weight"
    );
    for (gravity, expect) in [(g, (m * g + f_adh) / l.kn), (-g, (f_adh - m * g) / l.kn)] {
        let mut p = Particles::default();
        // Start just touching: adhesion acts only in contact.
        p.push_sphere(Vec3::new(0.0, R - 1e-7, 0.0), R, RHO);
        let floor = Wall::plane(Vec3::zeros(), Vec3::y(), 0.4);
        let mut cfg = config(l, 1e-5, 0.4, gravity);
        cfg.adhesion = adhesion;
        let mut sys = System::new(p, vec![floor], cfg).unwrap();
        sys.run(30_000);
        let overlap = R - sys.p.pos[0].y;
        assert!(
            (overlap / expect - 1.0).abs() < 1e-3,
            "g={gravity}: {overlap} vs {expect}"
        );
    }
    // Without adhesion, hanging under the plane it falls off.
    let mut p = Particles::default();
    p.push_sphere(Vec3::new(0.0, R - 1e-7, 0.0), R, RHO);
    let floor = Wall::plane(Vec3::zeros(), Vec3::y(), 0.4);
    let mut sys = System::new(p, vec![floor], config(l, 1e-5, 0.4, -g)).unwrap();
    sys.run(10_000);
    assert!(sys.p.pos[0].y > 2.0 * R);
}

/// Periodic z: two spheres on either side of the boundary collide through it.
#[test]
fn periodic_z_pairs_interact_through_the_boundary() {
    let l = law(0.9, 5e-4);
    let lz = 0.012;
    let mut p = Particles::default();
    p.push_sphere(Vec3::new(0.0, 0.0, R + 2e-5), R, RHO);
    p.push_sphere(Vec3::new(0.0, 0.0, lz - R - 2e-5), R, RHO);
    p.vel[0].z = -0.1;
    p.vel[1].z = 0.1;
    let mut cfg = config(l, 1e-5, 0.4, 0.0);
    cfg.domain.periodic_z = Some((0.0, lz));
    let mut sys = System::new(p, vec![], cfg).unwrap();
    sys.run(400);
    // They bounced: velocities reversed, with restitution 0.9.
    assert!(sys.p.vel[0].z > 0.0 && sys.p.vel[1].z < 0.0);
    assert!(((sys.p.vel[0].z - sys.p.vel[1].z) / 0.2 - 0.9).abs() < 0.02);
    for x in &sys.p.pos {
        assert!(x.z >= 0.0 && x.z < lz, "wrapped into the period: {}", x.z);
    }
}

/// A corner: a sphere dropped onto the lower end of a half-plane wall bounces off the edge.
#[test]
fn half_plane_edge_is_a_corner() {
    let l = law(0.9, 5e-4);
    let mut p = Particles::default();
    // The wall is the half-plane x = 0, y ≥ 0; the sphere rises into its lower edge.
    p.push_sphere(Vec3::new(0.0, -R - 1e-5, 0.005), R, RHO);
    p.vel[0].y = 0.1;
    let wall = Wall::half_plane_z([0.0, 0.0], [0.0, 1.0], 0.0);
    let mut sys = System::new(p, vec![wall], config(l, 1e-5, 0.0, 0.0)).unwrap();
    sys.run(300);
    assert!(
        sys.p.vel[0].y < 0.0,
        "reflected by the edge: {}",
        sys.p.vel[0].y
    );
    // The same sphere beside the wall face slides past it untouched when moving along it.
    let mut p = Particles::default();
    p.push_sphere(Vec3::new(R + 1e-4, -0.01, 0.005), R, RHO);
    p.vel[0].y = 0.1;
    let mut sys = System::new(p, vec![wall], config(l, 1e-5, 0.0, 0.0)).unwrap();
    sys.run(2000);
    assert!((sys.p.vel[0].y - 0.1).abs() < 1e-12 && sys.p.vel[0].x == 0.0);
}

#[test]
fn bad_parameters_name_the_field() {
    let l = law(0.9, 5e-4);
    let mut p = Particles::default();
    p.push_sphere(Vec3::zeros(), R, RHO);
    let mut cfg = config(l, 1e-5, 0.4, 9.81);
    cfg.friction.particle = -0.1;
    let err = System::new(p.clone(), vec![], cfg).err().unwrap();
    assert!(err.to_string().starts_with("mu_p:"), "{err}");
    let mut cfg = config(l, 0.0, 0.4, 9.81);
    cfg.dt = 0.0;
    assert!(System::new(p.clone(), vec![], cfg)
        .err()
        .unwrap()
        .to_string()
        .starts_with("dt_s:"));
    let e = ContactLaw::from_restitution(1.5, 5e-4, 1e-6).err().unwrap();
    assert!(e.to_string().starts_with("e:"), "{e}");
    let mut cfg = config(l, 1e-5, 0.4, 9.81);
    cfg.rolling = RollingModel::ConstantTorque { mu_r: -1.0 };
    assert!(System::new(p, vec![], cfg)
        .err()
        .unwrap()
        .to_string()
        .starts_with("mu_r:"));
}

/// Velocity Verlet is exact for a constant acceleration, so a particle that starts from a
/// given velocity in free fall follows x0 + v0 t − g t²/2 to rounding. The force at t = 0
/// must not kick it (a half kick at construction put it g dt t / 2 ahead), and a wall that
/// is disabled when the system is built must not push it.
#[test]
fn free_fall_from_the_given_state_is_exact() {
    let l = law(0.9, 5e-4);
    let g = 9.81;
    let dt = 1e-5;
    let mut p = Particles::default();
    // Resting on a floor that is open from the start.
    p.push_sphere(Vec3::new(0.0, R, 0.0), R, RHO);
    p.push_sphere(Vec3::new(0.01, 0.02, 0.0), R, RHO);
    p.vel[1] = Vec3::new(0.05, 0.3, 0.0);
    let mut floor = Wall::plane(Vec3::zeros(), Vec3::y(), 0.4);
    floor.enabled = false;
    let mut sys = System::new(p, vec![floor], config(l, dt, 0.4, g)).unwrap();
    let (y0, v0) = ([R, 0.02], [0.0, 0.3]);
    for n in [1u64, 10, 100, 1000] {
        let done = sys.stats.steps;
        sys.run(n - done.min(n));
        let t = sys.stats.steps as f64 * dt;
        for i in 0..2 {
            let y = y0[i] + v0[i] * t - 0.5 * g * t * t;
            let v = v0[i] - g * t;
            assert!(
                (sys.p.pos[i].y - y).abs() < 1e-12,
                "particle {i} after {} steps: y = {} expected {y}",
                sys.stats.steps,
                sys.p.pos[i].y
            );
            assert!((sys.p.vel[i].y - v).abs() < 1e-12, "v = {}", sys.p.vel[i].y);
        }
        assert!((sys.p.pos[1].x - (0.01 + 0.05 * t)).abs() < 1e-15);
    }
}

fn reinsert_config(l: ContactLaw, x: (f64, f64), z: (f64, f64)) -> SystemConfig {
    let mut cfg = config(l, 1e-5, 0.4, 0.0);
    cfg.domain.recycle_y = Some(Recycle {
        y_lo: 0.0,
        y_hi: 0.05,
        mode: RecycleMode::Reinsert { x, z },
    });
    cfg
}

fn state_of(sys: &System, id: u32) -> (Vec3, Vec3) {
    let i = sys.p.id.iter().position(|&k| k == id).unwrap();
    (sys.p.pos[i], sys.p.vel[i])
}

/// A particle that leaves the bottom of a re-insertion column comes back at the top, as deep
/// below it as it had fallen below the bottom, at a free (x, z) of the feed box, with its
/// velocity; nothing joins the bottom to the top (no images, no contact).
#[test]
fn reinsertion_puts_a_particle_back_at_a_free_place_of_the_feed_box() {
    let l = law(0.9, 5e-4);
    let (bx, bz) = ((-0.01, 0.01), (0.0, 0.004));
    let mut p = Particles::default();
    // Resting particles filling part of the top.
    for k in 0..5 {
        p.push_sphere(
            Vec3::new(-0.008 + 0.004 * k as f64, 0.05 - R, 0.002),
            R,
            RHO,
        );
    }
    // Leaving at the bottom, falling.
    p.push_sphere(Vec3::new(0.0, -0.3 * R, 0.002), R, RHO);
    p.vel[5] = Vec3::new(0.01, -0.5, 0.02);
    let sys = System::new(p, vec![], reinsert_config(l, bx, bz)).unwrap();
    assert_eq!(sys.stats.recycled, 1);
    assert_eq!(sys.stats.reinsert_raised, 0);
    let (x, v) = state_of(&sys, 5);
    assert_eq!(x.y, -0.3 * R + 0.05, "its depth is kept");
    assert_eq!(v, Vec3::new(0.01, -0.5, 0.02), "and its velocity");
    assert!(x.x >= bx.0 + R && x.x <= bx.1 - R, "x = {}", x.x);
    assert!(x.z >= bz.0 + R && x.z <= bz.1 - R, "z = {}", x.z);
    for id in 0..5 {
        let (a, _) = state_of(&sys, id);
        assert!((a - x).norm() >= 2.0 * R, "overlaps particle {id}");
    }
    assert_eq!(sys.pair_counts().1, 0);
}

/// Where the feed box has no free place (a particle sits in all of it), the arrival is
/// raised until it just touches what is in the way, and that is counted.
#[test]
fn reinsertion_into_a_full_feed_box_raises_the_particle() {
    let l = law(0.9, 5e-4);
    // A box exactly one particle wide: every centre it allows is (0, ·, R).
    let (bx, bz) = ((-R, R), (0.0, 2.0 * R));
    let mut p = Particles::default();
    p.push_sphere(Vec3::new(0.0, 0.05 - R, R), R, RHO);
    p.push_sphere(Vec3::new(0.0, -0.5 * R, R), R, RHO);
    let sys = System::new(p, vec![], reinsert_config(l, bx, bz)).unwrap();
    assert_eq!(sys.stats.recycled, 1);
    assert_eq!(sys.stats.reinsert_raised, 1);
    assert_eq!(sys.stats.reinsert_retries, u64::from(REINSERT_TRIES - 1));
    let (a, _) = state_of(&sys, 0);
    let (b, _) = state_of(&sys, 1);
    assert!(b.y > a.y);
    assert!(
        ((b - a).norm() - 2.0 * R).abs() < 1e-9 * R,
        "{}",
        (b - a).norm() / R
    );
}

/// Eq 3.1 is one kernel on two paths: the batched plain pairs, and the scalar path that
/// adds the extensions. With rolling resistance switched on at μr = 0 (the scalar path, with
/// no effect) a falling pile follows the plain path's trajectory exactly — so a change to the
/// law cannot reach one kind of pair contact and miss the other.
#[test]
fn plain_and_extension_paths_agree_bitwise() {
    let plain = by_id(&falling_pile(2, RollingModel::None, 5));
    for rolling in [
        RollingModel::ConstantTorque { mu_r: 0.0 },
        RollingModel::Epsd {
            mu_r: 0.0,
            eta_r: 0.3,
        },
    ] {
        let ext = falling_pile(2, rolling, 5);
        assert!(ext.stats.rebuilds > 10 && ext.p.len() > 500);
        // `==` on f64: a torque of −0 on one path and +0 on the other is the same number.
        assert_eq!(plain, by_id(&ext), "{rolling:?}");
    }
}

/// The pair kernel lists pairs two ways — eight at a time in AVX-512 registers where the CPU
/// has them, one at a time everywhere — and both must give the same forces to the bit: a
/// falling pile in a closed box, and one periodic in z (so that pairs wrap and the rows
/// across the boundary cut the wide listing's runs), followed 3000 steps either way.
#[test]
fn wide_and_portable_listings_agree_bitwise() {
    if !Listing::fastest_is_wide() {
        eprintln!("this CPU has no AVX-512: both listings are the portable one here");
    }
    for periodic in [false, true] {
        let run = |listing: Listing| {
            let mut sys = if periodic {
                pile_in(1, RollingModel::None, 5, true)
            } else {
                pile(1, RollingModel::None, 5)
            };
            sys.set_listing(listing);
            sys.run(3000);
            sys
        };
        let (wide, portable) = (run(Listing::Fastest), run(Listing::Portable));
        assert!(wide.stats.rebuilds > 10 && wide.p.len() > 500);
        assert!(wide.stats.max_overlap_over_d > 0.0, "the pile touches");
        assert_eq!(by_id(&wide), by_id(&portable), "periodic {periodic}");
    }
}

/// What a report says of the listing is what the pass runs: the choice, the CPU, and the
/// scalar kernel wherever rolling resistance is on (whatever the choice).
#[test]
fn listing_in_use_names_the_kernel_the_pass_runs() {
    let [plain, rolling] = both_kernels();
    let mut sys = pile(1, plain, 5);
    let fastest = if Listing::fastest_is_wide() {
        "avx512"
    } else {
        "portable"
    };
    assert_eq!(sys.listing_in_use(), fastest);
    sys.set_listing(Listing::Portable);
    assert_eq!(sys.listing_in_use(), "portable");
    let mut sys = pile(1, rolling, 5);
    for listing in [Listing::Fastest, Listing::Portable] {
        sys.set_listing(listing);
        assert_eq!(sys.listing_in_use(), "scalar");
    }
}

/// An oblique pair–pair collision whose tangential speed friction can stop: the contact
/// slides at first (the tangential force at the Coulomb bound μ|Fn|), then sticks (below it),
/// and the tangential impulse stays within μ times the normal one, |Jt| ≤ μ Jn, as eq 3.1's
/// cap demands of every step.
#[test]
fn oblique_pair_contact_slides_then_sticks_within_the_coulomb_bound() {
    let (e, tc, mu) = (0.9, 5e-4, 0.4);
    let l = law(e, tc);
    // Fast enough that the tangential spring outgrows μ times the normal one (kt/kn vt/vn =
    // 2/7 · 1.5 > μ): the contact slides until unloading lets the spring hold.
    let (vn, vt) = (0.2, 0.3);
    let mut p = Particles::default();
    p.push_sphere(Vec3::new(-R - 1e-6, 0.0, 0.0), R, RHO);
    p.push_sphere(Vec3::new(R + 1e-6, 0.0, 0.0), R, RHO);
    p.vel[0] = Vec3::new(0.5 * vn, 0.5 * vt, 0.0);
    p.vel[1] = Vec3::new(-0.5 * vn, -0.5 * vt, 0.0);
    let dt = tc / 500.0;
    let mut cfg = config(l, dt, mu, 0.0);
    cfg.sort_every = 0;
    let mut sys = System::new(p, vec![], cfg).unwrap();
    let a = sys.p.id.iter().position(|&id| id == 0).unwrap();
    let b = 1 - a;
    let (mut jn, mut jt) = (0.0, Vec3::zeros());
    let mut phases: Vec<bool> = Vec::new();
    for _ in 0..10_000 {
        sys.step();
        let d = sys.p.pos[a] - sys.p.pos[b];
        if d.norm() >= 2.0 * R {
            if phases.is_empty() {
                continue;
            }
            break;
        }
        let n = d.normalize();
        let f = sys.p.force[a];
        let f_n = f.dot(&n);
        let f_t = f - f_n * n;
        let bound = mu * f_n.abs();
        assert!(
            f_t.norm() <= bound * (1.0 + 1e-9),
            "step {}: |Ft| {} > μ|Fn| {bound}",
            phases.len(),
            f_t.norm()
        );
        phases.push(f_t.norm() >= bound * (1.0 - 1e-9));
        jn += f_n.abs() * dt;
        jt += f_t * dt;
    }
    assert!(phases.len() > 100, "contact over {} steps", phases.len());
    let first_stick = phases
        .iter()
        .position(|&slip| !slip)
        .expect("the contact sticks");
    assert!(
        first_stick > 100 && phases[first_stick..].iter().all(|&slip| !slip),
        "one sliding phase of {first_stick} steps, then sticking to the end of {}",
        phases.len()
    );
    // Mostly sliding: the impulses are in the ratio μ, and never beyond it.
    assert!(
        jt.norm() <= mu * jn * (1.0 + 1e-12) && jt.norm() > 0.95 * mu * jn,
        "|Jt| {} vs μ Jn {}",
        jt.norm(),
        mu * jn
    );
    // The pair leaves with less tangential speed than it came with (friction took it).
    let v_t_after = (sys.p.vel[a] - sys.p.vel[b]).y;
    assert!(v_t_after.abs() < vt, "tangential speed {v_t_after} vs {vt}");
}
