#[path = "../tests/common/corpus.rs"]
mod corpus;
use specula_analysis::*;
fn main() {
    let filter = std::env::args().nth(1).unwrap_or_default();
    let cfg = FitConfig {
        use_sigma: std::env::var("W").is_ok(),
        ..FitConfig::default()
    };
    for c in corpus::corpus()
        .into_iter()
        .chain(corpus::demo_corpus())
        .filter(|c| c.name.contains(&filter))
    {
        println!("== {}", c.name);
        match fit_curve(&c.curve, &c.spec, &cfg) {
            Ok(f) => {
                println!(
                    "sse {:.6e} iters {} evals {} screened {} best {}",
                    f.sse(),
                    f.report.n_iterations,
                    f.report.n_evals,
                    f.search.screened,
                    f.search.best
                );
                for s in &f.search.starts {
                    println!("   {:?} {:?} {} {:?}", s.origin, s.sse, s.outcome, s.start);
                }
                for w in &f.warnings {
                    println!("   W {:?}: {}", w.kind, w.message);
                }
                println!("   params {:?}", f.report.values());
            }
            Err(e) => println!("ERR {e}"),
        }
        if std::env::var("REF").is_ok() {
            reference(&c);
            from_truth(&c);
            sse_truth(&c);
            scan_vs_point(&c);
        }
        let single = FitConfig {
            search: Search::single(),
            ..cfg
        };
        match fit_curve(&c.curve, &c.spec, &single) {
            Ok(f) => println!("single sse {:.6e} {:?}", f.sse(), f.report.values()),
            Err(e) => println!("single ERR {e}"),
        }
    }
}
#[allow(dead_code)]
fn reference(c: &corpus::CorpusCurve) {
    let cfg = FitConfig {
        use_sigma: false,
        search: Search::with_starts(256),
        ..FitConfig::default()
    };
    let f = fit_curve(&c.curve, &c.spec, &cfg).unwrap();
    let b = &f.search.starts[f.search.best];
    println!(
        "REF sse {:.6e} from {:?} {:?} -> {:?} n_at_best {}",
        f.sse(),
        b.origin,
        b.start,
        f.report.values(),
        f.search.n_at_best
    );
}
#[allow(dead_code)]
pub fn from_truth(c: &corpus::CorpusCurve) {
    let cfg = FitConfig {
        use_sigma: false,
        search: Search::single(),
        ..FitConfig::default()
    };
    match fit_curve_from(&c.curve, &c.truth.unwrap(), &cfg) {
        Ok(f) => println!(
            "TRUTH start {:?} -> sse {:.6e} {:?} {:?}",
            c.truth.unwrap().params(),
            f.sse(),
            f.report.values(),
            f.search.starts[0].outcome
        ),
        Err(e) => println!("TRUTH err {e}"),
    }
}
#[allow(dead_code)]
pub fn sse_truth(c: &corpus::CorpusCurve) {
    let m = specula_brdf::Model::new(c.truth.unwrap()).unwrap();
    let mut sse = 0.0;
    for (t, y) in c.curve.theta_r_deg.iter().zip(&c.curve.brdf) {
        let f = m
            .eval_in_plane(
                c.curve.id.theta_i_deg,
                *t,
                1550.0,
                specula_brdf::Polarization::S,
            )
            .unwrap();
        let r = f.ln() - y.ln();
        if r.abs() > 0.2 {
            println!("  t {t} f {f:e} y {y:e}");
        }
        sse += r * r;
    }
    println!("SSE at truth {sse}");
}
#[allow(dead_code)]
pub fn scan_vs_point(c: &corpus::CorpusCurve) {
    let m = specula_brdf::Model::new(c.truth.unwrap()).unwrap();
    let scan =
        specula_brdf::InPlaneScan::new(c.curve.id.theta_i_deg, &c.curve.theta_r_deg).unwrap();
    let mut out = vec![0.0; c.curve.theta_r_deg.len()];
    m.eval_scan(&scan, 1550.0, specula_brdf::Polarization::S, &mut out)
        .unwrap();
    let mut worst: f64 = 0.0;
    for (i, t) in c.curve.theta_r_deg.iter().enumerate() {
        let f = m
            .eval_in_plane(
                c.curve.id.theta_i_deg,
                *t,
                1550.0,
                specula_brdf::Polarization::S,
            )
            .unwrap();
        worst = worst.max(((out[i] - f) / f).abs());
        if ((out[i] - f) / f).abs() > 1e-12 {
            println!("  diff at {t}: scan {:e} point {f:e}", out[i]);
        }
    }
    println!("scan vs point worst rel {worst:e}");
}
