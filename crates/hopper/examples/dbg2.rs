use hopper::*;
fn main() {
    let spec = Preset::Smoke.spec();
    let mut o = RunOptions { threads: 2, bed_dir: Some("/tmp/beds".into()), progress: None };
    let bed = run::obtain_bed(&spec, &mut o).unwrap();
    let mut sys = run::build_system(&spec, bed.to_particles(spec.rho_kg_m3), 2, true).unwrap();
    for s in 0..2530 {
        sys.step();
        if s >= 2505 {
            let i = (0..sys.p.len()).find(|&k| sys.p.id[k] == 267).unwrap();
            let mut near = vec![];
            for j in 0..sys.p.len() { if j != i { let d = (sys.p.pos[i]-sys.p.pos[j]).norm(); if d < sys.p.radius[i]+sys.p.radius[j] { near.push((sys.p.id[j], d, sys.p.pos[j].y, sys.p.vel[j].y)); } } }
            println!("{s} y={:.5} vy={:.3} f={:?} near={:?}", sys.p.pos[i].y, sys.p.vel[i].y, sys.p.force[i].as_slice(), near);
        }
    }
}
