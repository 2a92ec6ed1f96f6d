use dem::*;
fn main() {
    let r = 0.93e-3;
    let l = ContactLaw::from_restitution(0.9, 5e-4, 4e-6).unwrap();
    let mut p = Particles::default();
    p.push_sphere(Vec3::new(-r - 1e-5, 0.0, 0.0), r, 2470.0);
    p.push_sphere(Vec3::new(r + 1e-5, 0.0, 0.0), r, 2470.0);
    p.vel[0].x = 0.1; p.vel[1].x = -0.1;
    let cfg = SystemConfig { law: l, friction: Friction { particle: 0.4, fixed: 0.4 }, rolling: RollingModel::None, adhesion: Adhesion::default(), gravity: Vec3::zeros(), dt: 1e-6, skin: 0.5e-3, domain: Domain::default(), threads: 1, sort_every: 10 };
    let mut s = System::new(p, vec![], cfg).unwrap();
    for _ in 0..20 { s.run(50); println!("{:?} {:?} {:?}", s.pair_counts(), s.p.pos[0].x - s.p.pos[1].x, s.p.force[0]); }
}
