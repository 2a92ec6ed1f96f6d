//! `hopper simulate CASE --out DIR` end to end on the smoke preset, and its input errors.
#![allow(clippy::unwrap_used)]

use std::process::Command;

fn hopper() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_hopper"));
    c.env(
        "HOPPER_BED_DIR",
        std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("cli-beds"),
    );
    c
}

#[test]
fn simulate_writes_result_profile_and_massflow() {
    let dir = tempfile::tempdir().unwrap();
    let case = dir.path().join("case.toml");
    std::fs::write(
        &case,
        "preset = \"smoke\"\nmu_g = 0.2\nwarmup_s = 0.1\nmeasure_s = 0.1\n",
    )
    .unwrap();
    let out = dir.path().join("out");
    let o = hopper()
        .args([
            "simulate",
            case.to_str().unwrap(),
            "--set",
            "mu_w=0.5",
            "--quiet",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("result.json")).unwrap()).unwrap();
    for key in [
        "mass_flow_g_s",
        "mass_flow_se_g_s",
        "max_overlap_over_d",
        "particles",
        "steps",
        "particle_steps_per_s",
    ] {
        assert!(r[key].is_number(), "result.json lacks {key}");
    }
    assert_eq!(r["spec"]["mu_g"], 0.2);
    assert_eq!(r["spec"]["mu_w"], 0.5);
    assert_eq!(r["steps"], 20_000);
    assert!(r["mass_flow_g_s"].as_f64().unwrap() > 10.0);
    let profile = std::fs::read_to_string(out.join("profile.csv")).unwrap();
    assert!(profile.starts_with("r_cm,theta_deg,vr_cm_s,vr_se_cm_s,vtheta_cm_s,vtheta_se_cm_s"));
    assert!(profile.lines().count() > 50);
    let mf = std::fs::read_to_string(out.join("massflow.csv")).unwrap();
    assert!(mf.starts_with("t_s,mass_flow_g_s"));
    assert!(mf.lines().count() >= 19);
}

#[test]
fn simulate_rejects_bad_parameters_by_name() {
    let dir = tempfile::tempdir().unwrap();
    for (args, want) in [
        (vec!["--preset", "smoke", "--set", "mu_p=-1"], "mu_p:"),
        (
            vec!["--preset", "smoke", "--set", "rho_kg_m3=0"],
            "rho_kg_m3:",
        ),
        (vec!["--preset", "smoke", "--set", "dt_s=0.001"], "dt_s:"),
        (vec!["--preset", "smoke", "--set", "d0_cm=30"], "d0_cm:"),
        (vec!["--preset", "smoke", "--set", "colour=red"], "colour:"),
        (vec!["--preset", "smoke", "--set", "mu_g"], "KEY=VALUE"),
        (vec!["--preset", "galactic"], "preset:"),
    ] {
        let o = hopper()
            .arg("simulate")
            .args(&args)
            .arg("--out")
            .arg(dir.path())
            .output()
            .unwrap();
        assert!(!o.status.success());
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(want), "{args:?}: {err}");
    }
}

/// `--snapshots` (issue 20) on the quick case: the run's numbers are those of the same run
/// without snapshots; the VTK series (read back with vtkio) and the LAMMPS dump hold every
/// bead of every frame, with the same values, at the times the `.pvd` index names.
#[test]
fn snapshots_of_the_quick_case_read_back_and_change_nothing() {
    use vtkio::model::{Attribute, DataSet, Vtk};
    let dir = tempfile::tempdir().unwrap();
    let run = |out: &std::path::Path, snapshots: bool| {
        let mut c = hopper();
        c.args([
            "simulate",
            "--preset",
            "quick",
            "--set",
            "warmup_s=0.03",
            "--set",
            "measure_s=0.05",
            "--quiet",
            "--threads",
            "2",
            "--out",
        ])
        .arg(out);
        if snapshots {
            c.args(["--snapshots", "0.02"]);
        }
        let o = c.output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stderr).to_string()
    };
    let (plain, snap) = (dir.path().join("plain"), dir.path().join("snap"));
    run(&plain, false);
    let said = run(&snap, true);
    let read = |d: &std::path::Path, f: &str| std::fs::read_to_string(d.join(f)).unwrap();
    assert_eq!(read(&plain, "profile.csv"), read(&snap, "profile.csv"));
    assert_eq!(read(&plain, "massflow.csv"), read(&snap, "massflow.csv"));
    let r: serde_json::Value = serde_json::from_str(&read(&snap, "result.json")).unwrap();
    let n = (r["particles"].as_u64().unwrap() + r["fixed_particles"].as_u64().unwrap()) as usize;
    let dt = r["dt_s"].as_f64().unwrap();
    let steps = r["steps"].as_u64().unwrap();

    // The index: a frame at t = 0, every 0.02 s, and one at the end (0.08 s) unless that
    // falls on the interval.
    let every = (0.02 / dt).round() as u64;
    let frames = steps / every + 1 + u64::from(!steps.is_multiple_of(every));
    assert!(said.contains(&format!("{frames} snapshots")), "{said}");
    let s = snap.join("snapshots");
    let pvd = read(&s, "beads.pvd");
    let times: Vec<f64> = pvd
        .split("timestep=\"")
        .skip(1)
        .map(|x| x[..x.find('"').unwrap()].parse().unwrap())
        .collect();
    assert_eq!(times.len() as u64, frames, "{pvd}");
    for (k, t) in times.iter().enumerate() {
        let want = (k as f64 * 0.02).min(0.08);
        assert!(
            (t - want).abs() < 1.5 * dt,
            "frame {k}: t = {t}, not {want}"
        );
    }
    let dump = export::snapshot::read_dump(&s.join("beads.lammpstrj")).unwrap();
    assert_eq!(dump.len() as u64, frames);
    let last = dump.len() - 1;
    for (k, frame) in dump.iter().enumerate() {
        assert_eq!(frame.rows.len(), n, "frame {k}: every bead");
        assert!((frame.step as f64 * dt - times[k]).abs() < 1e-9);
        let vtu = s.join(format!("beads_{k:05}.vtu"));
        let Vtk {
            data: DataSet::UnstructuredGrid { pieces, .. },
            ..
        } = Vtk::import(&vtu).unwrap()
        else {
            panic!("{} is not an unstructured grid", vtu.display())
        };
        let piece = pieces
            .into_iter()
            .next()
            .unwrap()
            .into_loaded_piece_data(None)
            .unwrap();
        assert_eq!(piece.num_points(), n);
        let points = piece.points.cast_into::<f64>().unwrap();
        let array = |name: &str| -> Vec<f64> {
            piece
                .data
                .point
                .iter()
                .find_map(|a| match a {
                    Attribute::DataArray(d) if d.name == name => d.data.clone().cast_into::<f64>(),
                    _ => None,
                })
                .unwrap_or_else(|| panic!("{name} missing from {}", vtu.display()))
        };
        let (ids, vel, radius, contacts, front) = (
            array("id"),
            array("velocity_m_s"),
            array("radius_m"),
            array("contacts"),
            array("front_layer"),
        );
        for (i, row) in frame.rows.iter().enumerate() {
            // Columns: id type x y z vx vy vz ωx ωy ωz radius contacts front.
            assert_eq!(row[0], ids[i], "frame {k} bead {i}: id");
            for c in 0..3 {
                assert_eq!(
                    row[2 + c],
                    points[3 * i + c],
                    "frame {k} bead {i}: position"
                );
                assert_eq!(row[5 + c], vel[3 * i + c], "frame {k} bead {i}: velocity");
            }
            assert_eq!(row[11], radius[i]);
            assert_eq!(row[12], contacts[i]);
            assert_eq!(row[13], front[i]);
        }
        // What a frame of this hopper must look like: ids in order, the glass-wall layers
        // populated, beads touching, nothing far outside the box.
        assert!(ids.windows(2).all(|w| w[0] < w[1]));
        let in_front = front.iter().filter(|&&f| f == 1.0).count();
        assert!(
            in_front > n / 10 && in_front < n,
            "frame {k}: {in_front} of {n} in front"
        );
        let mean_contacts = contacts.iter().sum::<f64>() / n as f64;
        eprintln!("frame {k}: t = {:.3} s, {in_front} of {n} in front, {mean_contacts:.2} contacts per bead", times[k]);
        // A dense packing, not a gas: at rest about four contacts a bead (frictional
        // spheres), flowing fewer, never below one.
        let floor = if k == 0 { 3.0 } else { 1.0 };
        assert!(
            mean_contacts > floor,
            "frame {k}: {mean_contacts} contacts per bead"
        );
        let top = r["spec"]["height_cm"].as_f64().unwrap() * 1e-2;
        assert!(frame.rows.iter().all(|row| row[3] < top + 0.01));
    }
    // At the opening the bed is at rest; by the end it flows out of the orifice.
    let speed = |f: &export::snapshot::DumpFrame| {
        f.rows
            .iter()
            .map(|r| (r[5] * r[5] + r[6] * r[6] + r[7] * r[7]).sqrt())
            .fold(0.0, f64::max)
    };
    assert!(speed(&dump[0]) < 0.05, "at rest: {}", speed(&dump[0]));
    assert!(speed(&dump[last]) > 0.2, "flowing: {}", speed(&dump[last]));
    // The walls: two sidewalls and the two glass plates.
    let Vtk {
        data: DataSet::PolyData { pieces, .. },
        ..
    } = Vtk::import(s.join("walls.vtp")).unwrap()
    else {
        panic!("walls.vtp is not poly data")
    };
    let walls = pieces
        .into_iter()
        .next()
        .unwrap()
        .into_loaded_piece_data(None)
        .unwrap();
    assert_eq!(walls.num_points(), 16);
    assert_eq!(walls.polys.unwrap().num_cells(), 4);
}
