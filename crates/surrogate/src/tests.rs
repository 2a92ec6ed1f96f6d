use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

use crate::*;

fn unit_box(d: usize) -> Domain {
    Domain::new((0..d).map(|i| (format!("x{i}"), 0.0, 1.0)).collect()).expect("box")
}

fn grid3(domain: &Domain) -> Vec<Vec<f64>> {
    let mut out = Vec::new();
    for a in [0.0, 0.5, 1.0] {
        for b in [0.0, 0.5, 1.0] {
            for c in [0.0, 0.5, 1.0] {
                out.push(domain.from_unit(&[a, b, c]));
            }
        }
    }
    out
}

#[test]
fn the_normal_functions_match_tabulated_values() {
    assert!((cdf(0.0) - 0.5).abs() < 1e-15);
    assert!((cdf(1.959_963_984_540_054) - 0.975).abs() < 1e-9);
    assert!((phi(0.0) - 0.398_942_280_401_432_7).abs() < 1e-15);
    // P(|e| ≤ 1) for e ~ N(0, 1) is 0.6827; EI of N(0, 1) below 0 is φ(0).
    assert!((p_within(0.0, 1.0, 1.0) - 0.682_689_492_137_085_9).abs() < 1e-9);
    assert!((expected_improvement(0.0, 1.0, 0.0) - phi(0.0)).abs() < 1e-15);
    assert_eq!(expected_improvement(2.0, 0.0, 1.0), 0.0);
    assert_eq!(p_within(0.5, 0.0, 1.0), 1.0);
}

/// A smooth function from 27 grid points and 20 Halton points: the GP's mean is within a
/// few percent of the function's range away from the data, its variance vanishes at a
/// noise-free observation and grows away from the data.
#[test]
fn a_gp_reproduces_a_smooth_function_and_knows_where_it_is_unsure() {
    let d = unit_box(3);
    let f = |x: &[f64]| (2.0 * x[0]).sin() + x[1] * x[1] - 0.5 * x[0] * x[2];
    let mut pts = grid3(&d);
    pts.extend(halton(20, 3));
    let obs: Vec<Observation> = pts
        .iter()
        .map(|x| Observation {
            x: x.clone(),
            y: f(x),
            noise_var: 0.0,
        })
        .collect();
    let gp = Gp::fit(&d, &obs).expect("fit");
    let mut worst: f64 = 0.0;
    for u in halton(300, 3).into_iter().skip(40) {
        worst = worst.max((gp.predict(&u).0 - f(&u)).abs());
    }
    assert!(worst < 0.05, "worst error {worst}, range ≈ 2");
    let (_, v_at) = gp.predict(&obs[13].x);
    assert!(v_at < 1e-4, "variance at a datum {v_at}");
    let d1 = unit_box(1);
    let obs1: Vec<Observation> = [0.0, 0.1, 0.2, 0.3]
        .iter()
        .map(|x| Observation {
            x: vec![*x],
            y: x * 2.0,
            noise_var: 1e-6,
        })
        .collect();
    let gp1 = Gp::fit(&d1, &obs1).expect("fit 1-d");
    assert!(gp1.predict(&[0.9]).1 > 10.0 * gp1.predict(&[0.15]).1);
}

/// Known per-point noise weighs the observations: of two values at one point that disagree
/// with the trend on either side, the one stated as precise pulls the mean towards itself,
/// whichever it is, and the vague one does not.
#[test]
fn an_observation_s_own_noise_sets_its_weight() {
    let d = unit_box(1);
    let mean_at_half = |precise: f64, vague: f64| {
        let mut obs: Vec<Observation> = (0..9)
            .map(|i| Observation {
                x: vec![i as f64 / 8.0],
                y: i as f64 / 8.0,
                noise_var: 1e-3,
            })
            .collect();
        obs[4].y = precise;
        obs[4].noise_var = 1e-6;
        obs.push(Observation {
            x: vec![0.5],
            y: vague,
            noise_var: 1.0,
        });
        Gp::fit(&d, &obs).expect("fit").predict(&[0.5]).0
    };
    let a = mean_at_half(0.6, 0.4);
    let b = mean_at_half(0.4, 0.6);
    assert!(a > 0.52, "precise 0.6, vague 0.4: mean {a}");
    assert!(b < 0.48, "precise 0.4, vague 0.6: mean {b}");
    assert!(
        ((a - 0.5) - (0.5 - b)).abs() < 0.01,
        "not symmetric: {a} {b}"
    );
}

#[test]
fn bad_inputs_are_refused_with_their_index() {
    let d = unit_box(2);
    assert!(matches!(
        Gp::fit(&d, &[]),
        Err(Error::TooFew { got: 0, .. })
    ));
    let mut obs: Vec<Observation> = halton(5, 2)
        .into_iter()
        .map(|x| Observation {
            x,
            y: 1.0,
            noise_var: 0.0,
        })
        .collect();
    obs[3].y = f64::NAN;
    assert!(matches!(
        Gp::fit(&d, &obs),
        Err(Error::BadObservation { index: 3, .. })
    ));
    assert!(Domain::new(vec![("mu_g".into(), 0.2, 0.1)]).is_err());
}

/// A synthetic calibration with a known truth: ṁ falls along a μg–μp trade-off, the field
/// is 60 bins linear in the parameters, "measured" from the truth with Gaussian errors (so
/// the posterior's likelihood is the world's own), and the simulator's ṁ has a small SE.
struct World {
    truth: Vec<f64>,
    mdot_meas: f64,
    w: Vec<[f64; 3]>,
    data: Vec<f64>,
}

const TOL: f64 = 0.05;
const SIM_SE: f64 = 0.003;
const BINS: usize = 60;
const SENS: f64 = 2.0;

fn mdot(u: &[f64]) -> f64 {
    // Relative to 229 g/s: friction slows the flow, μg and μp nearly trade off.
    229.0 * (1.3 - 0.4 * u[0] - 0.3 * u[1] - 0.1 * u[2] + 0.05 * u[0] * u[1])
}

impl World {
    /// `weak`: the field's sensitivity along μg − μp relative to the others.
    fn new(seed: u64, weak: f64) -> Self {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
        let n01 = Normal::new(0.0, 1.0).expect("normal");
        let truth: Vec<f64> = (0..3)
            .map(|_| 0.2 + 0.6 * rand::Rng::gen::<f64>(&mut rng))
            .collect();
        let mdot_meas = mdot(&truth) * (1.0 + 0.5 * TOL * n01.sample(&mut rng));
        // Fixed bin sensitivities (the same in every world), weak along μg − μp.
        let mut wr = rand_pcg::Pcg64::seed_from_u64(7);
        let w: Vec<[f64; 3]> = (0..BINS)
            .map(|_| {
                let a = n01.sample(&mut wr);
                let b = n01.sample(&mut wr);
                let c = n01.sample(&mut wr);
                // Along (1, −1, 0)/√2 the field is `weak` times as sensitive.
                let s = (a - b) / 2.0;
                let t = (a + b) / 2.0;
                [t + weak * s, t - weak * s, c]
            })
            .collect();
        let model = |u: &[f64], w: &[f64; 3]| SENS * (w[0] * u[0] + w[1] * u[1] + w[2] * u[2]);
        let data = w
            .iter()
            .map(|wi| model(&truth, wi) + n01.sample(&mut rng))
            .collect();
        Self {
            truth,
            mdot_meas,
            w,
            data,
        }
    }

    fn chi2_dof(&self, u: &[f64]) -> f64 {
        self.w
            .iter()
            .zip(&self.data)
            .map(|(w, d)| (SENS * (w[0] * u[0] + w[1] * u[1] + w[2] * u[2]) - d).powi(2))
            .sum::<f64>()
            / BINS as f64
    }

    /// One "case": the simulator's relative ṁ error (with its SE) and ln χ²/dof.
    fn run(&self, u: &[f64], rng: &mut rand_pcg::Pcg64) -> (Observation, Observation) {
        let n01 = Normal::new(0.0, 1.0).expect("normal");
        let m = mdot(u) * (1.0 + SIM_SE * n01.sample(rng));
        (
            Observation {
                x: u.to_vec(),
                y: (m - self.mdot_meas) / self.mdot_meas,
                noise_var: SIM_SE * SIM_SE,
            },
            Observation {
                x: u.to_vec(),
                y: self.chi2_dof(u).ln(),
                noise_var: 1e-6,
            },
        )
    }
}

struct Outcome {
    best_grid: f64,
    best_refined: f64,
    covered: [bool; 3],
    refined: usize,
    post: Posterior,
}

/// The grid, then refinement in batches of 2 up to `budget`, then the posterior.
fn calibrate(world: &World, seed: u64, budget: usize) -> Outcome {
    let d = unit_box(3);
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed + 1000);
    let (mut mass, mut field): (Vec<Observation>, Vec<Observation>) =
        grid3(&d).iter().map(|u| world.run(u, &mut rng)).unzip();
    let dist = |u: &[f64]| {
        u.iter()
            .zip(&world.truth)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    // The ranking's best: within the tolerance, lowest field misfit (else closest ṁ).
    let best = |mass: &[Observation], field: &[Observation]| -> Vec<f64> {
        let ok: Vec<usize> = (0..mass.len())
            .filter(|i| mass[*i].y.abs() <= TOL)
            .collect();
        let i = if ok.is_empty() {
            (0..mass.len())
                .min_by(|a, b| mass[*a].y.abs().total_cmp(&mass[*b].y.abs()))
                .unwrap_or(0)
        } else {
            *ok.iter()
                .min_by(|a, b| field[**a].y.total_cmp(&field[**b].y))
                .unwrap_or(&0)
        };
        mass[i].x.clone()
    };
    let best_grid = dist(&best(&mass, &field));
    let mut refined = 0;
    while refined < budget {
        let problem = Problem {
            domain: &d,
            mass: &mass,
            field: &field,
            tolerance: TOL,
        };
        let existing: Vec<Vec<f64>> = mass.iter().map(|o| o.x.clone()).collect();
        let opts = AcquireOptions {
            batch: 2.min(budget - refined),
            seed,
            ..Default::default()
        };
        let p = propose(&problem, &existing, &opts).expect("propose");
        if p.points.is_empty() {
            break;
        }
        for u in &p.points {
            let (m, f) = world.run(u, &mut rng);
            mass.push(m);
            field.push(f);
            refined += 1;
        }
    }
    let mass_gp = Gp::fit(&d, &mass).expect("mass GP");
    let field_gp = Gp::fit(&d, &field).expect("field GP");
    let birge = birge_ratio(&field_gp, &field);
    let lik = Likelihood {
        mass_rel_sd: 0.5 * TOL,
        n_bins: BINS as f64,
        birge,
    };
    let post = posterior(
        &d,
        &mass_gp,
        Some(&field_gp),
        &lik,
        &SamplerOptions {
            seed,
            ..Default::default()
        },
    );
    let covered = [0, 1, 2].map(|i| {
        let m = &post.marginals[i];
        m.ci95.0 <= world.truth[i] && world.truth[i] <= m.ci95.1
    });
    Outcome {
        best_grid,
        best_refined: dist(&best(&mass, &field)),
        covered,
        refined,
        post,
    }
}

/// In a world whose field pins every direction, the refined optimum (the ranking's best
/// case) lands within 0.2 box widths of the truth with a budget of 8 cases in each of 8
/// worlds, and on average at most 0.6 of the grid's best case's distance. (The data's own
/// errors put the χ² minimum itself ≈ 0.1 from the truth: posterior SD ≈ 0.065 per axis.)
#[test]
fn refinement_finds_a_known_optimum_within_its_budget() {
    let mut grid_sum = 0.0;
    let mut refined_sum = 0.0;
    for seed in 1..=8 {
        let w = World::new(seed, 1.0);
        let o = calibrate(&w, seed, 8);
        eprintln!(
            "world {seed}: best grid case {:.3} from the truth, best after {} refined {:.3}",
            o.best_grid, o.refined, o.best_refined
        );
        assert!(o.best_refined < 0.2, "world {seed}: {:.3}", o.best_refined);
        grid_sum += o.best_grid;
        refined_sum += o.best_refined;
    }
    eprintln!(
        "mean distance: grid {:.3}, refined {:.3}",
        grid_sum / 8.0,
        refined_sum / 8.0
    );
    assert!(refined_sum < 0.6 * grid_sum, "{refined_sum} vs {grid_sum}");
}

/// Where the field is ten times less sensitive along μg − μp and ṁ falls with μg + μp, the
/// least pinned direction the posterior reports is that trade-off, and it is reported as
/// not pinned while the best pinned direction is.
#[test]
fn the_posterior_names_the_direction_the_data_do_not_pin() {
    for seed in 1..=4 {
        let w = World::new(seed, 0.1);
        let o = calibrate(&w, seed, 4);
        let dirs = &o.post.directions;
        eprintln!(
            "world {seed}: {:?}",
            dirs.iter()
                .map(|d| (d.label.clone(), d.sd_ratio))
                .collect::<Vec<_>>()
        );
        let weakest = &dirs[0];
        assert!(
            weakest.vector[0] * weakest.vector[1] < 0.0 && weakest.vector[2].abs() < 0.3,
            "world {seed}: least pinned direction {} is not the μg–μp trade-off",
            weakest.label
        );
        assert!(
            weakest.sd_ratio > 2.0 * dirs[1].sd_ratio,
            "world {seed}: {dirs:?}"
        );
        assert_eq!(dirs[2].verdict, "pinned", "world {seed}: {dirs:?}");
    }
}

/// Over 50 seeded worlds the 95 % credible interval of each parameter covers the truth in
/// at least 45 (90 %).
#[test]
fn the_95_percent_intervals_cover_the_truth_in_90_percent_of_worlds() {
    let mut hits = [0usize; 3];
    for seed in 1..=50 {
        let w = World::new(seed, 1.0);
        let o = calibrate(&w, seed, 4);
        for i in 0..3 {
            hits[i] += usize::from(o.covered[i]);
        }
    }
    eprintln!("coverage of the 95 % intervals over 50 worlds: {hits:?}");
    for (i, h) in hits.iter().enumerate() {
        assert!(*h >= 45, "parameter {i}: covered in {h} of 50 worlds");
    }
}
