//! A hopper case as a LAMMPS input deck that reproduces it (issue 20): `in.hopper` (the
//! set-up, every line commented), `data.hopper` (the case's settled bed, atom_style sphere)
//! and `hopper_lammps.py` (the driver `in.hopper` calls through LAMMPS's `python` command: the
//! warm-up and measuring window, the project's recycling, and the outputs in the project's
//! formats — `massflow.csv`, `profile.csv`, `summary.json`). Run it with `lmp -in in.hopper`
//! in its directory; it needs LAMMPS with the GRANULAR and PYTHON packages and the `lammps`
//! Python module (Debian: `lammps`, `python3-lammps`), nothing of this project.
//!
//! What `bench/lammps/` (issue 14) validated against our runs is what this writes: Hookean
//! contacts with tangential history (`gran/hooke/history`; `pair granular` with `rolling sds`
//! for the EPSD rolling resistance), the sidewalls as prisms ending at the orifice edge, the
//! glass walls as z planes (or periodic z without them), y an open axis, our recycling every
//! 50 steps; grit as a frozen second atom type with the sidewall friction. A model extension
//! LAMMPS has no counterpart for (cohesion, constant-torque rolling) is refused, naming the key.

use std::fmt::Write as _;

use hopper::bed::Bed;
use hopper::Case;

/// A case LAMMPS cannot reproduce, or a bed that is not the case's.
#[derive(Debug, thiserror::Error)]
pub enum DeckError {
    /// `key` is the case parameter LAMMPS has no counterpart for.
    #[error("{key}: {reason}")]
    Unsupported { key: &'static str, reason: String },
    #[error("bed: {0}")]
    Bed(String),
}

/// The three files of a deck.
#[derive(Clone, Debug)]
pub struct Deck {
    pub input: String,
    pub data: String,
    pub driver: String,
}

impl Deck {
    /// Writes `in.hopper`, `data.hopper` and `hopper_lammps.py` into `dir` (created).
    pub fn write(&self, dir: &std::path::Path) -> std::io::Result<()> {
        std::fs::create_dir_all(dir)?;
        std::fs::write(dir.join("in.hopper"), &self.input)?;
        std::fs::write(dir.join("data.hopper"), &self.data)?;
        std::fs::write(dir.join("hopper_lammps.py"), &self.driver)
    }
}

/// Steps between recycling passes (ours recycles at each neighbour rebuild, about every 40).
pub const RECYCLE_EVERY_STEPS: u64 = 50;
/// Draws for a free place before a recycled bead is raised (dem's `REINSERT_TRIES`).
const TRIES: u32 = dem::REINSERT_TRIES;

/// Whether LAMMPS can reproduce `case`: an error names the first parameter it has no
/// counterpart for. Cheap (no bed), so callers check before settling one.
pub fn supported(case: &Case) -> Result<(), DeckError> {
    let s = case.spec();
    let unsupported = |key: &'static str, reason: &str| {
        Err(DeckError::Unsupported {
            key,
            reason: reason.to_string(),
        })
    };
    if s.surface_energy_j_m2 > 0.0 {
        return unsupported(
            "surface_energy_j_m2",
            "LAMMPS's granular styles have JKR/DMT cohesion, not our adhesion model; no deck",
        );
    }
    if s.mu_r > 0.0 && s.rolling_model != hopper::spec::RollingKind::Epsd {
        return unsupported(
            "rolling_model",
            "constant_torque rolling resistance has no LAMMPS counterpart (use epsd: `rolling sds`)",
        );
    }
    Ok(())
}

/// The deck of `case` from its settled bed `bed` (`hopper::run::obtain_bed`); `label` names
/// the case in the files' headers.
pub fn deck(case: &Case, bed: &Bed, label: &str) -> Result<Deck, DeckError> {
    supported(case)?;
    let s = case.spec();
    let has_grit = s.grit.is_some() || s.grit_d_mm.is_some();
    if (bed.fixed > 0) != has_grit {
        return Err(DeckError::Bed(format!(
            "{} fixed beads in a case {} grit",
            bed.fixed,
            if has_grit { "with" } else { "without" }
        )));
    }
    let grit = bed.fixed > 0;
    if bed.key != case.bed_key() {
        return Err(DeckError::Bed(format!(
            "bed {} is not this case's ({})",
            bed.key,
            case.bed_key()
        )));
    }
    let (d, g, st) = (case.derived(), case.geometry(), case.steps());
    let dt = d.dt;
    let steps = |secs: f64| (secs / dt).round() as u64;
    let mbin = steps(s.massflow_bin_s).max(1);
    let sample = st.sample_every;
    let meas = st.measure;
    let (fx, fz) = match hopper::system::feed_mode(case) {
        dem::RecycleMode::Reinsert { x, z } => (x, z),
        _ => {
            return Err(DeckError::Bed(
                "the case does not recycle by reinsertion".into(),
            ))
        }
    };
    let skin = s.skin_over_d * s.d_mean_mm * 1e-3;
    // Grit needs per-type friction (μw between a bead and a grit bead), which only `pair
    // granular` has.
    let granular = s.mu_r > 0.0 || grit;
    let mut v = String::new();
    let mut var = |name: &str, value: f64, what: &str| {
        let _ = writeln!(v, "variable    {name:<8} equal {value:?}    # {what}");
    };
    var("dt", dt, "time step (s)");
    var("skin", skin, "neighbour skin (m)");
    var("d0", g.d0, "orifice width D0 (m)");
    var("B", g.b, "gap between the glass walls (m)");
    var("tw", g.theta_w, "wedge half-angle theta_w (rad)");
    var(
        "height",
        g.height,
        "top of the column, where recycled beads re-enter (m)",
    );
    let (boundary_z, glass) = if g.front_back_walls {
        ("f", true)
    } else {
        ("p", false)
    };
    let mut i = String::new();
    let _ = write!(
        i,
        "# {label}: a hopper-calib case as a LAMMPS deck (issue 20). Run: lmp -in in.hopper
# (LAMMPS with GRANULAR and PYTHON; Python module `lammps`). Writes massflow.csv, profile.csv
# (the glass-wall layers' field in hopper-calib's CSV format, paper units) and summary.json.
# The quasi-2D wedge hopper of Yogi & Khakhar: half-angle {tw_deg} deg, orifice {d0_cm} cm,
# glass {b_cm} cm apart; {n} beads of the case's settled bed; simulator {sim}.
# SI units throughout.

{v}
units           si
atom_style      sphere
# x fixed (the hopper's width plus a margin), y open (shrink-wrapped: no periodic image
# joins the exit jet to the feed; the driver recycles), z fixed between the glass walls, or
# periodic over the gap when the case has no glass.
boundary        f m {boundary_z}
comm_modify     vel yes
processors      * 1 1
read_data       data.hopper
# The beads (type 1; type 2, if any, is the grit glued on the sidewalls): the walls, gravity
# and the integration act on them alone.
group           beads type 1
",
        tw_deg = s.theta_w_deg,
        d0_cm = s.d0_cm,
        b_cm = s.b_cm,
        n = bed.mobile,
        sim = hopper::SIMULATOR_VERSION,
    );
    // The contact law with a friction coefficient, written out with its numbers (a LAMMPS
    // variable inside quotes is not substituted, so no `${..}` in these lines).
    let (kn, gn, kt, gt, gtr) = (
        d.kn,
        d.gamma_n,
        s.kt_over_kn * d.kn,
        s.gamma_t_over_gamma_n * d.gamma_n,
        s.gamma_t_over_gamma_n,
    );
    let (pair, wall_law) = if granular {
        let m = s.rho_kg_m3 * std::f64::consts::PI / 6.0 * (s.d_mean_mm * 1e-3).powi(3);
        // Our EPSD rolling model in LAMMPS's `rolling sds` terms (bench/lammps/README.md).
        let kroll = 2.25 * kn * s.mu_r * s.mu_r;
        let grollp = 6.0 * s.eta_r * s.mu_r * (0.7 * m * kn).sqrt();
        let grollw = 3.0 * s.eta_r * s.mu_r * (1.4 * m * kn).sqrt();
        let (roll_p, roll_w) = if s.mu_r > 0.0 {
            (
                format!(" rolling sds {kroll:?} {grollp:?} {:?}", s.mu_r),
                format!(" rolling sds {kroll:?} {grollw:?} {:?}", s.mu_r),
            )
        } else {
            (String::new(), String::new())
        };
        let law = format!(
            "hooke {kn:?} {gn:?} damping mass_velocity tangential linear_history {kt:?} {gtr:?}"
        );
        let coeffs = if grit {
            format!(
                "# Type 1: the beads; type 2: the grit glued on the sidewalls (frozen below). A bead
# on a grit bead has the sidewall friction mu_w (grit is the wall's material) and, with the
# grit frozen, the bead's own mass as m_eff, as ours; grit on grit never interacts.
pair_coeff      1 1 {law} {mup:?}{roll_p}
pair_coeff      1 2 {law} {muw:?}{roll_w}
pair_coeff      2 2 {law} {muw:?}{roll_w}
",
                mup = s.mu_p,
                muw = s.mu_w,
            )
        } else {
            format!("pair_coeff      * * {law} {:?}{roll_p}\n", s.mu_p)
        };
        (
            format!(
                "# Contacts: pair granular with our law: hooke kn gamma_n with damping mass_velocity
# (normal damping gamma_n m_eff v_n, as gran/hooke/history's dampflag 1), linear_history kt
# and gamma_t/gamma_n, the friction, and (mu_r = {mur:?} > 0) the sds rolling spring-dashpot
# for our EPSD rolling resistance.
pair_style      granular
{coeffs}",
                mur = s.mu_r,
            ),
            Box::new(move |mu: f64| format!("granular {law} {mu:?}{roll_w}"))
                as Box<dyn Fn(f64) -> String>,
        )
    } else {
        (
            format!(
                "# Contacts: eq 3.1, Hookean with tangential history; dampflag 1 is our damping
# (F_n = kn delta - m_eff gamma_n v_n, F_t = -(kt s + m_eff gamma_t v_t), capped at mu F_n).
# kn kt gamma_n gamma_t mu_p:
pair_style      gran/hooke/history {kn:?} {kt:?} {gn:?} {gt:?} {mup:?} 1
pair_coeff      * *
",
                mup = s.mu_p,
            ),
            Box::new(move |mu: f64| format!("hooke/history {kn:?} {kt:?} {gn:?} {gt:?} {mu:?} 1"))
                as Box<dyn Fn(f64) -> String>,
        )
    };
    i.push_str(&pair);
    if grit {
        i.push_str(
            "# The grit never moves (it is not integrated, and fix freeze zeroes its force and
# torque) and has infinite mass in the contacts' m_eff (the pair style asks fix freeze);
# grit-grit pairs are not even listed.
group           grit type 2
fix             frz grit freeze
neigh_modify    exclude type 2 2
",
        );
    }
    let _ = write!(
        i,
        "neighbor        ${{skin}} bin
neigh_modify    delay 0 every 1 check yes
timestep        ${{dt}}

# Sidewalls: a 1 cm prism behind each inclined face, from the orifice edge (y = 0,
# x = +-D0/2) up at +-theta_w to 5 cm above the top; the beads see its outside. The orifice is open
# (no floor): the case's discharge.
variable        ytop equal ${{height}}+0.05
variable        xy   equal ${{ytop}}*tan(${{tw}})
variable        xr0  equal 0.5*${{d0}}
variable        xr1  equal ${{xr0}}+0.01
variable        xl1  equal -0.5*${{d0}}
variable        xl0  equal ${{xl1}}-0.01
variable        xyl  equal -${{xy}}
variable        zw0  equal -0.01
variable        zw1  equal ${{B}}+0.01
region          wallR prism ${{xr0}} ${{xr1}} 0.0 ${{ytop}} ${{zw0}} ${{zw1}} ${{xy}} 0.0 0.0 side out units box
region          wallL prism ${{xl0}} ${{xl1}} 0.0 ${{ytop}} ${{zw0}} ${{zw1}} ${{xyl}} 0.0 0.0 side out units box
fix             wR beads wall/gran/region {sw} region wallR
fix             wL beads wall/gran/region {sw} region wallL
",
        sw = wall_law(s.mu_w),
    );
    if glass {
        let _ = writeln!(
            i,
            "# The front and back glass: planes z = 0 and z = B with the glass friction mu_g.
fix             glass beads wall/gran {} zplane 0.0 ${{B}}",
            wall_law(s.mu_g)
        );
    } else {
        i.push_str("# No glass walls (front_back_walls = false): z is periodic over the gap.\n");
    }
    let _ = write!(
        i,
        "fix             grav beads gravity 9.81 vector 0.0 -1.0 0.0
fix             integ beads nve/sphere

thermo_style    custom step time atoms ke
thermo_modify   norm no flush yes lost error
thermo          10000

# The discharge: {warm} steps of warm-up ({warm_s:.4} s), then {meas} steps measured
# ({meas_s:.4} s), driven from hopper_lammps.py: recycling every {every} steps, the glass-wall
# layers sampled every {sample} steps, the mass flow counted every {mbin} steps.
python          hopper_run input 1 SELF format p file hopper_lammps.py
python          hopper_run invoke
",
        warm = st.warmup,
        warm_s = st.warmup as f64 * dt,
        meas = meas,
        meas_s = meas as f64 * dt,
        every = RECYCLE_EVERY_STEPS,
    );

    let mut py = String::new();
    let _ = write!(
        py,
        "# hopper_lammps.py: the driver of in.hopper for {label} (written by `hopper export lammps`).
# The case's constants (SI, steps):
CASE = {label:?}
SEED = {seed}
DT = {dt:?}
WARM = {warm}
MEAS = {meas}
MBIN = {mbin}
SAMPLE = {sample}
CHUNK = {every}
TRIES = {TRIES}
EXIT = {exit:?}
HEIGHT = {height:?}
D0 = {d0:?}
B = {b:?}
TW = {tw:?}
DMEAN = {dmean:?}
FX0, FX1 = {fx0:?}, {fx1:?}
FZ0, FZ1 = {fz0:?}, {fz1:?}
DR = {dr:?}
R_OFF = {roff:?}
DTHETA = {dth:?}
NBATCH = {nbatch}
MIN_SAMPLES = {min_samples}
MIN_ANGLES = 3
PERIODIC_Z = {periodic_z}
",
        periodic_z = if g.front_back_walls { "False" } else { "True" },
        seed = s.seed,
        warm = st.warmup,
        every = RECYCLE_EVERY_STEPS,
        exit = g.exit_depth,
        height = g.height,
        d0 = g.d0,
        b = g.b,
        tw = g.theta_w,
        dmean = case.d_mean_m(),
        fx0 = fx.0,
        fx1 = fx.1,
        fz0 = fz.0,
        fz1 = fz.1,
        dr = hopper::run::POLAR_DR_M,
        roff = hopper::run::POLAR_R_OFFSET_M,
        dth = hopper::run::POLAR_DTHETA_DEG.to_radians(),
        nbatch = hopper::run::FIELD_BATCHES,
        min_samples = hopper::run::MIN_BIN_SAMPLES,
    );
    py.push_str(include_str!("lammps/hopper_lammps.py"));

    Ok(Deck {
        input: i,
        data: data_file(case, bed, label),
        driver: py,
    })
}

/// The bed as a LAMMPS data file (atom_style sphere: id type diameter density x y z; type 2
/// the grit), ids 1…N in the bed's id order; the box: the hopper's top width plus four diameters in x, the
/// recycled column ±1 cm in y (shrink-wrapped while running), the glass gap ±1 mm in z (the
/// gap exactly when z is periodic).
fn data_file(case: &Case, bed: &Bed, label: &str) -> String {
    let (s, g) = (case.spec(), case.geometry());
    let mut beads: Vec<_> = bed.particles.iter().collect();
    beads.sort_by_key(|b| b.id);
    let rmax = beads.iter().map(|b| b.radius_m).fold(0.0, f64::max);
    let xhalf = g.half_width(g.height) + 4.0 * rmax;
    let (zlo, zhi) = if g.front_back_walls {
        (-1e-3, g.b + 1e-3)
    } else {
        (0.0, g.b)
    };
    let mut out = String::new();
    let _ = write!(
        out,
        "{label}: hopper-calib bed {key} ({n} beads, density {rho} kg/m3)

{n} atoms
{types} atom types

{xl:?} {xh:?} xlo xhi
{yl:?} {yh:?} ylo yhi
{zlo:?} {zhi:?} zlo zhi

Atoms # sphere

",
        key = bed.key,
        n = beads.len(),
        types = if bed.fixed > 0 { 2 } else { 1 },
        rho = s.rho_kg_m3,
        xl = -xhalf,
        xh = xhalf,
        yl = -g.exit_depth - 0.01,
        yh = g.height + 0.01,
    );
    for (k, b) in beads.iter().enumerate() {
        let _ = writeln!(
            out,
            "{} {} {:?} {:?} {:?} {:?} {:?}",
            k + 1,
            if b.fixed { 2 } else { 1 },
            2.0 * b.radius_m,
            s.rho_kg_m3,
            b.x_m,
            b.y_m,
            b.z_m
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use hopper::bed::BedParticle;

    fn case(sets: &[(&str, &str)]) -> Case {
        let sets: Vec<(String, String)> = sets
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        let spec = hopper::CaseSpec::from_file_and_sets(Some(hopper::Preset::Smoke), None, &sets)
            .expect("spec");
        Case::new(spec).expect("case")
    }

    /// A two-bead "bed" with the case's key: the deck's text, not a settled packing.
    fn bed(case: &Case) -> Bed {
        let p = |id, x| BedParticle {
            id,
            x_m: x,
            y_m: 0.01,
            z_m: 0.006,
            radius_m: 0.0008,
            fixed: false,
        };
        Bed {
            format: 2,
            key: case.bed_key(),
            particles: vec![p(7, 0.002), p(3, -0.002)],
            mobile: 2,
            fixed: 0,
            settled_height_cm: 1.0,
            solid_fraction: 0.6,
            settle_time_s: 0.1,
            settle_steps: 1,
        }
    }

    /// The first line of `text` that starts with `prefix`.
    fn line(text: &str, prefix: &str) -> String {
        text.lines()
            .find(|l| l.starts_with(prefix))
            .unwrap_or_else(|| panic!("no line starts with {prefix:?}"))
            .to_string()
    }

    /// The data file's atom lines.
    fn atoms(d: &Deck) -> Vec<&str> {
        d.data
            .lines()
            .skip_while(|l| !l.starts_with("Atoms"))
            .skip(2)
            .collect()
    }

    #[test]
    fn the_deck_carries_the_cases_law_walls_schedule_and_bed() {
        let c = case(&[("mu_g", "0.2"), ("mu_w", "0.5")]);
        let d = deck(&c, &bed(&c), "test").expect("deck");
        let k = c.derived();
        let kt = c.spec().kt_over_kn * k.kn;
        assert!(d.input.contains(&format!(
            "pair_style      gran/hooke/history {:?} {kt:?} {:?}",
            k.kn, k.gamma_n
        )));
        // μw at the sidewalls, μg at the glass, the orifice open (no floor), z fixed.
        let wall_line = |name: &str| line(&d.input, &format!("fix             {name} "));
        assert!(wall_line("wR").contains(" 0.5 1 region wallR"));
        assert!(wall_line("glass").contains(" 0.2 1 zplane 0.0 ${B}"));
        assert!(d.input.contains("boundary        f m f"));
        assert!(!d.input.contains("zplane 0.0 0.0"), "no floor");
        // The schedule in steps, the recycling box of our feed, the bed in id order.
        let st = c.steps();
        assert!(d.driver.contains(&format!("WARM = {}\n", st.warmup)));
        assert!(d.driver.contains(&format!("MEAS = {}\n", st.measure)));
        assert!(d.driver.contains("PERIODIC_Z = False"));
        assert!(d.driver.contains("def hopper_run(lmpptr):"));
        let atoms = atoms(&d);
        assert_eq!(atoms.len(), 2);
        assert!(atoms[0].starts_with("1 1 0.0016 ") && atoms[0].ends_with(" -0.002 0.01 0.006"));
        assert!(d.data.contains("2 atoms\n1 atom types"));
        // Every line of the deck is ASCII: LAMMPS 2021 reads no other.
        assert!(d.input.is_ascii());
    }

    #[test]
    fn without_glass_z_is_periodic_and_rolling_uses_pair_granular() {
        let c = case(&[("front_back_walls", "false"), ("mu_r", "0.05")]);
        let d = deck(&c, &bed(&c), "test").expect("deck");
        assert!(d.input.contains("boundary        f m p"));
        assert!(!d.input.contains("fix             glass"));
        assert!(d.input.contains("pair_style      granular"));
        assert!(d.input.contains(" rolling sds "));
        assert!(d.driver.contains("PERIODIC_Z = True"));
        assert!(d
            .data
            .contains(&format!("0.0 {:?} zlo zhi", c.geometry().b)));
    }

    #[test]
    fn grit_is_a_frozen_second_type_with_the_sidewall_friction() {
        let c = case(&[("grit", "80"), ("mu_w", "0.55")]);
        let mut b = bed(&c);
        b.particles[0].fixed = true;
        b.mobile = 1;
        b.fixed = 1;
        let d = deck(&c, &b, "test").expect("deck");
        assert!(d.input.contains("pair_style      granular"));
        let coeff = |types: &str| line(&d.input, &format!("pair_coeff      {types} "));
        assert!(coeff("1 1").ends_with(&format!(" {:?}", c.spec().mu_p)));
        assert!(coeff("1 2").ends_with(" 0.55"));
        assert!(d.input.contains("fix             frz grit freeze"));
        assert!(d.input.contains("neigh_modify    exclude type 2 2"));
        assert!(d.data.contains("2 atoms\n2 atom types"));
        // Bead id 7 is the grit: the second line of Atoms (ids in bed-id order).
        let atoms = atoms(&d);
        assert!(atoms[0].starts_with("1 1 ") && atoms[1].starts_with("2 2 "));
        // A grit bed for a case without grit (or the reverse) is not this case's.
        let plain = case(&[]);
        let mut wrong = bed(&plain);
        wrong.fixed = 1;
        assert!(matches!(deck(&plain, &wrong, "x"), Err(DeckError::Bed(_))));
    }

    #[test]
    fn what_lammps_lacks_is_refused_by_key_and_a_foreign_bed_too() {
        for (sets, key) in [
            (vec![("surface_energy_j_m2", "0.01")], "surface_energy_j_m2"),
            (
                vec![("mu_r", "0.1"), ("rolling_model", "constant_torque")],
                "rolling_model",
            ),
        ] {
            match supported(&case(&sets)) {
                Err(DeckError::Unsupported { key: k, .. }) => assert_eq!(k, key),
                other => panic!("{sets:?}: {other:?}"),
            }
        }
        let (a, b) = (case(&[]), case(&[("d_mean_mm", "1.4")]));
        assert!(matches!(deck(&a, &bed(&b), "x"), Err(DeckError::Bed(_))));
    }
}
