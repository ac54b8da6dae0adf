use specula_analysis::*;
use std::time::Instant;
fn main() {
    let ds = specula_demo::generate(&specula_demo::DemoConfig::default()).unwrap();
    let cs = curves(
        &ds,
        &specula_data::Selection {
            theta_i_deg: Some(30.0),
            ..Default::default()
        },
    );
    if let Ok(f) = std::env::var("ONE") {
        let c = cs.iter().find(|c| c.id.to_string().contains(&f)).unwrap();
        let fit = fit_curve(c, &ModelSpec::named("beckmann").unwrap(), &FitConfig::default()).unwrap();
        for s in &fit.search.starts { println!("{:?} {:?} {} {:?}", s.origin, s.sse, s.outcome, s.start); }
        println!("iters {} evals {} best {}", fit.report.n_iterations, fit.report.n_evals, fit.search.best);
        return;
    }
    let cs: Vec<_> = cs.into_iter().step_by(8).collect();
    for (name, search) in [("default", Search::default()), ("single", Search::single())] {
        for d in ["beckmann", "paper-exp"] {
            let spec = ModelSpec::named(d).unwrap();
            let cfg = FitConfig {
                search,
                ..FitConfig::default()
            };
            let t = Instant::now();
            let (mut starts, mut iters, mut n, mut hist) = (0, 0, 0, [0usize; 8]);
            for c in &cs {
                if let Ok(f) = fit_curve(c, &spec, &cfg) {
                    starts += f.search.starts.len();
                    iters += f.report.n_iterations;
                    n += 1;
                    hist[f.search.starts.len().min(7)] += 1;
                }
            }
            println!(
                "{name} {d}: {} fits {:.3} ms/fit, starts/fit {:.2}, iters/fit {:.1} hist {:?}",
                n,
                t.elapsed().as_secs_f64() * 1e3 / n as f64,
                starts as f64 / n as f64,
                iters as f64 / n as f64,
                hist
            );
        }
    }
}
