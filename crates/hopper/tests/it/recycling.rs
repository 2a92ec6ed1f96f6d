//! Issue 14: the recycling cannot couple the exit to the feed. During a discharge no contact
//! joins a bead at the bottom of the column to one at its top; the periodic column the
//! project had before does have such contacts (so the check can fail); the bed is cut at its
//! fill height; beds are written atomically and a bad bed file is settled again.
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

use dem::{Particles, RecycleMode, System};
use hopper::bed::Bed;
use hopper::run::{build_system, build_system_recycling, obtain_bed};
use hopper::{Case, CaseSpec, Preset, RunOptions};

fn bed_dir() -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("beds");
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn opts(threads: usize) -> RunOptions<'static> {
    RunOptions {
        threads,
        bed_dir: Some(bed_dir()),
        progress: None,
        cancel: None,
        snapshots: None,
    }
}

/// Pairs that touch in plain coordinates, by brute force (the hopper has glass walls, so no
/// axis is periodic): mobile–mobile and mobile–fixed.
fn touching_pairs(p: &Particles) -> usize {
    let mut n = 0;
    for i in 0..p.len() {
        for j in i + 1..p.len() {
            if p.is_fixed(i) && p.is_fixed(j) {
                continue;
            }
            let rs = p.radius[i] + p.radius[j];
            if (p.pos[i] - p.pos[j]).norm_squared() < rs * rs {
                n += 1;
            }
        }
    }
    n
}

/// Discharges `sys` for 0.15 s, then at 30 checks 2.5 ms apart compares the contacts the
/// engine evaluated with the pairs that touch in plain coordinates. Returns, per check, the
/// contacts the engine has beyond those: contacts through the column's period, whose two
/// beads lie on opposite sides of the recycling boundary.
fn contacts_across(sys: &mut System, dt: f64) -> Vec<i64> {
    sys.run((0.15 / dt).round() as u64);
    (0..30)
        .map(|_| {
            sys.run((0.0025 / dt).round() as u64);
            sys.pair_counts().1 as i64 - touching_pairs(&sys.p) as i64
        })
        .collect()
}

#[test]
fn no_contact_crosses_the_recycling_boundary() {
    let case = Case::new(Preset::Smoke.spec()).unwrap();
    let bed = obtain_bed(&case, &mut opts(2)).unwrap();
    let dt = case.derived().dt;
    let rho = case.spec().rho_kg_m3;
    let mut sys = build_system(&case, bed.to_particles(rho), 2, true).unwrap();
    let recycled0 = sys.stats.recycled;
    let across = contacts_across(&mut sys, dt);
    eprintln!(
        "re-insertion: contacts across the boundary per check {across:?}, {} beads recycled",
        sys.stats.recycled
    );
    assert!(
        sys.stats.recycled > recycled0 + 500,
        "the boundary was crossed"
    );
    assert!(across.iter().all(|&c| c == 0), "{across:?}");

    // The periodic column (the set-up before issue 14): the exit jet touches the beads at the
    // top through the period.
    let mut sys =
        build_system_recycling(&case, bed.to_particles(rho), 2, Some(RecycleMode::Periodic))
            .unwrap();
    let across = contacts_across(&mut sys, dt);
    eprintln!("periodic: contacts across the boundary per check {across:?}");
    assert!(across.iter().all(|&c| c >= 0));
    assert!(
        across.iter().filter(|&&c| c > 0).count() >= 10,
        "{across:?}"
    );
}

/// The floor is open from the system's first force evaluation: no bead of the bed gets half
/// a step of its support when the discharge starts. The beads resting on the floor over the
/// orifice feel the column above them pushing down and nothing below; with the floor's
/// reaction in the first force (the defect issue 14 found) they were pushed up by the weight
/// of the column.
#[test]
fn the_discharge_starts_with_the_floor_open() {
    let case = Case::new(Preset::Smoke.spec()).unwrap();
    let bed = obtain_bed(&case, &mut opts(1)).unwrap();
    let sys = build_system(&case, bed.to_particles(case.spec().rho_kg_m3), 1, true).unwrap();
    assert!(!sys.walls()[hopper::geometry::WALL_FLOOR].enabled);
    let g = case.geometry();
    let d = case.d_mean_m();
    let on_floor: Vec<usize> = (0..sys.p.len())
        .filter(|&i| {
            !sys.p.is_fixed(i) && sys.p.pos[i].y < 0.6 * d && sys.p.pos[i].x.abs() < 0.4 * g.d0
        })
        .collect();
    assert!(on_floor.len() > 3, "{} beads on the floor", on_floor.len());
    // (A bead that touches nothing but the floor feels no force at all.) The floor's reaction
    // would push up with about the column's weight; a neighbour's contact may leave a push up
    // of a millionth of that, so the bound is a thousandth of the bead's own weight.
    for &i in &on_floor {
        let weight = sys.p.mass(i) * 9.81;
        assert!(
            sys.p.force[i].y <= 1e-3 * weight,
            "bead {i} at y = {:.2e} m: F_y = {:.3e} N",
            sys.p.pos[i].y,
            sys.p.force[i].y
        );
    }
    let pushed = on_floor.iter().filter(|&&i| sys.p.force[i].y < 0.0).count();
    assert!(
        2 * pushed > on_floor.len(),
        "{pushed} of {} pushed down",
        on_floor.len()
    );
}

/// The bed is poured taller than asked, settled and cut at the fill height: its top is the
/// fill height (within a bead), whatever solid fraction the packing reaches, which the bed
/// reports.
#[test]
fn the_bed_is_cut_at_its_fill_height() {
    for preset in [Preset::Smoke, Preset::Quick] {
        let case = Case::new(preset.spec()).unwrap();
        let spec = case.spec();
        let bed = obtain_bed(&case, &mut opts(2)).unwrap();
        let d = spec.d_mean_mm / 10.0;
        eprintln!(
            "{}: {} beads, top {:.3} cm (fill {}), φ {:.4}",
            preset.name(),
            bed.mobile,
            bed.settled_height_cm,
            spec.fill_height_cm,
            bed.solid_fraction
        );
        assert!(
            bed.settled_height_cm <= spec.fill_height_cm + 0.01
                && bed.settled_height_cm > spec.fill_height_cm - d,
            "top {} cm, fill {} cm",
            bed.settled_height_cm,
            spec.fill_height_cm
        );
        assert!(
            bed.solid_fraction > 0.5 && bed.solid_fraction < 0.62,
            "φ = {}",
            bed.solid_fraction
        );
    }
}

/// Workers settling the same bed at once each write a file of their own and rename it into
/// place: every write succeeds and the bed read back is whole. A bed file that does not
/// parse is settled again and replaced, not a failure of the case.
#[test]
fn beds_are_written_atomically_and_bad_ones_are_settled_again() {
    let spec =
        CaseSpec::from_file_and_sets(Some(Preset::Smoke), None, &[("seed".into(), "31".into())])
            .unwrap();
    let case = Case::new(spec).unwrap();
    let bed = hopper::bed::make_bed(&case, 2, &mut |_, _| {}).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(format!("bed-{}.json", case.bed_key()));
    std::thread::scope(|s| {
        for _ in 0..8 {
            s.spawn(|| bed.save(&path).unwrap());
        }
    });
    assert_eq!(Bed::load(&path).unwrap(), bed);
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(left.len(), 1, "temporary files left: {left:?}");

    // Cut short, as by a crash of an older writer: obtain_bed settles it again.
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(&path, &text[..text.len() / 2]).unwrap();
    let mut o = RunOptions {
        threads: 2,
        bed_dir: Some(dir.path().to_path_buf()),
        progress: None,
        cancel: None,
        snapshots: None,
    };
    let again = obtain_bed(&case, &mut o).unwrap();
    assert_eq!(again, bed, "settling is deterministic");
    assert_eq!(Bed::load(&path).unwrap(), bed, "the bad file was replaced");
}
