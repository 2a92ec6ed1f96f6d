use hopper::*;
fn main() {
    let spec = Preset::Smoke.spec();
    let mut o = RunOptions { threads: 2, bed_dir: Some("/tmp/beds".into()), progress: None };
    let bed = run::obtain_bed(&spec, &mut o).unwrap();
    let ids: Vec<u32> = std::env::args().skip(1).map(|a| a.parse().unwrap()).collect();
    let mut sys = run::build_system(&spec, bed.to_particles(spec.rho_kg_m3), 2, true).unwrap();
    let mut last = 0.09;
    for s in 0..2700 {
        let rb = sys.stats.rebuilds;
        sys.step();
        if !ids.is_empty() && s > 2000 {
            let mut line = format!("{s} rb={} ", sys.stats.rebuilds - rb);
            for &id in &ids {
                let i = (0..sys.p.len()).find(|&k| sys.p.id[k] == id).unwrap();
                line += &format!(" [{:.5} {:.5} {:.5} v {:.3}]", sys.p.pos[i].x, sys.p.pos[i].y, sys.p.pos[i].z, sys.p.vel[i].y);
            }
            println!("{line}");
        }
        if ids.is_empty() && sys.stats.max_overlap_over_d > last + 0.02 {
            last = sys.stats.max_overlap_over_d;
            if let Some((i, Some(j), _, ov)) = sys.deepest_contact() {
                println!("step {s} ov {ov:.3} ids {} {}", sys.p.id[i], sys.p.id[j]);
            }
        }
    }
}
