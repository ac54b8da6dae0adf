//! The fit-trust corpus (`tests/common/corpus.rs`): for every curve, the default fit
//! against a 256-start search of the same family, the single-start fit (the estimate
//! only) beside it, n + ik against real n, and the time of a default fit.
//!
//! Run: `cargo bench -p specula-analysis --bench corpus` (part of `cargo xtask bench`).
//! Prints one line per class of curve and the totals BENCHMARKS.md quotes.

#[path = "../tests/common/corpus.rs"]
mod corpus;

use std::time::Instant;

use specula_analysis::{
    BatchControl, CurveFit, FitConfig, FresnelSpec, Search, WarningKind, fit_curve, run_batch,
};
use specula_brdf::{Model, ModelParams};

/// Largest share of lobe `which` of `p` in the model over the curve's points, by
/// specula-brdf directly (independent of the fit's own diagnosis).
fn lobe_share(fit: &CurveFit, which: usize) -> f64 {
    let p = fit.params;
    let mut q: ModelParams = p;
    q.rho_d = 0.0;
    for j in (0..3).filter(|&j| j != which) {
        if let Some(l) = q.lobe_at_mut(j) {
            l.rho_s = 0.0;
        }
    }
    let (full, lobe) = (Model::new(p).unwrap(), Model::new(q).unwrap());
    let id = &fit.id;
    let mut share: f64 = 0.0;
    for &t in &[
        -60.0,
        -30.0,
        0.0,
        10.0,
        20.0,
        30.0,
        45.0,
        60.0,
        75.0,
        id.theta_i_deg,
    ] {
        if let (Ok(a), Ok(b)) = (
            lobe.eval_in_plane(id.theta_i_deg, t, id.lambda_nm, id.polarization),
            full.eval_in_plane(id.theta_i_deg, t, id.lambda_nm, id.polarization),
        ) {
            if b > 0.0 {
                share = share.max(a / b);
            }
        }
    }
    share
}

struct Row {
    name: String,
    class: String,
    default_sse: Option<f64>,
    single_sse: Option<f64>,
    best_sse: Option<f64>,
    nk_sse: Option<f64>,
    n_sse: Option<f64>,
    collapsed_unreported: bool,
    default_s: f64,
    single_s: f64,
    n_points: usize,
    /// Iterations and model evaluations of the default fit (totals over its search).
    default_work: (usize, usize),
}

fn main() {
    let filter = std::env::var("CORPUS_FILTER").unwrap_or_default();
    let curves: Vec<corpus::CorpusCurve> = corpus::corpus()
        .into_iter()
        .chain(corpus::demo_corpus())
        .filter(|c| c.name.contains(filter.as_str()))
        .collect();
    let cfg = FitConfig {
        use_sigma: false,
        ..FitConfig::default()
    };
    let single = FitConfig {
        search: Search::single(),
        ..cfg
    };
    let reference = FitConfig {
        search: Search::with_starts(256),
        ..cfg
    };
    let t0 = Instant::now();
    let out = run_batch(curves.len(), &BatchControl::none(), |i| {
        let c = &curves[i];
        let time = |cfg: &FitConfig| {
            let t = Instant::now();
            let mut r = fit_curve(&c.curve, &c.spec, cfg);
            let mut reps = 1;
            while t.elapsed().as_secs_f64() < 0.02 {
                r = fit_curve(&c.curve, &c.spec, cfg);
                reps += 1;
            }
            (r, t.elapsed().as_secs_f64() / reps as f64)
        };
        let (d, default_s) = time(&cfg);
        let (s, single_s) = time(&single);
        let best = fit_curve(&c.curve, &c.spec, &reference)
            .ok()
            .map(|f| f.sse());
        let (nk, n) = if c.spec.lobe_distributions().len() == 1 {
            (
                fit_curve(&c.curve, &c.spec.with_fresnel(FresnelSpec::ComplexNk), &cfg)
                    .ok()
                    .map(|f| f.sse()),
                d.as_ref().ok().map(|f| f.sse()),
            )
        } else {
            (None, None)
        };
        let collapsed_unreported = d.as_ref().is_ok_and(|f| {
            (0..f.params.n_lobes()).any(|w| lobe_share(f, w) < 1e-3)
                && !f
                    .warnings
                    .iter()
                    .any(|w| w.kind == WarningKind::LobeCollapsed)
        });
        Row {
            name: c.name.clone(),
            class: c.name.split(" θi").next().unwrap_or("").to_string()
                + if c.name.contains("sub-sample") {
                    " sub-sample"
                } else {
                    ""
                },
            default_sse: d.as_ref().ok().map(|f| f.sse()),
            default_work: d
                .as_ref()
                .map_or((0, 0), |f| (f.report.n_iterations, f.report.n_evals)),
            single_sse: s.ok().map(|f| f.sse()),
            best_sse: best,
            nk_sse: nk,
            n_sse: n,
            collapsed_unreported,
            default_s,
            single_s,
            n_points: c.curve.theta_r_deg.len(),
        }
    });
    let rows: Vec<Row> = out.results.into_iter().flatten().collect();
    let within = |sse: Option<f64>, best: Option<f64>| match (sse, best) {
        (Some(s), Some(b)) => s <= b * 1.005 + 1e-300,
        _ => false,
    };
    println!(
        "fit-trust corpus: {} curves, {:.1} s (load {})",
        rows.len(),
        t0.elapsed().as_secs_f64(),
        std::fs::read_to_string("/proc/loadavg")
            .unwrap_or_default()
            .split(' ')
            .next()
            .unwrap_or("?")
    );
    println!(
        "{:<34} {:>6} {:>14} {:>14} {:>10} {:>10}",
        "class", "curves", "default ≤0.5%", "single ≤0.5%", "default ms", "single ms"
    );
    let mut classes: Vec<String> = rows.iter().map(|r| r.class.clone()).collect();
    classes.sort();
    classes.dedup();
    for class in &classes {
        let rs: Vec<&Row> = rows.iter().filter(|r| &r.class == class).collect();
        let nd = rs
            .iter()
            .filter(|r| within(r.default_sse, r.best_sse))
            .count();
        let ns = rs
            .iter()
            .filter(|r| within(r.single_sse, r.best_sse))
            .count();
        let med = |f: &dyn Fn(&Row) -> f64| {
            let mut v: Vec<f64> = rs.iter().map(|r| f(r)).collect();
            v.sort_by(f64::total_cmp);
            v[v.len() / 2] * 1e3
        };
        println!(
            "{:<34} {:>6} {:>14} {:>14} {:>10.3} {:>10.3}",
            class,
            rs.len(),
            format!("{nd}/{}", rs.len()),
            format!("{ns}/{}", rs.len()),
            med(&|r| r.default_s),
            med(&|r| r.single_s)
        );
    }
    for r in &rows {
        if !within(r.default_sse, r.best_sse) {
            println!(
                "  outside 0.5%: {}: default {:?} single {:?} best {:?}",
                r.name, r.default_sse, r.single_sse, r.best_sse
            );
        }
    }
    let n = rows.len();
    let nd = rows
        .iter()
        .filter(|r| within(r.default_sse, r.best_sse))
        .count();
    let ns = rows
        .iter()
        .filter(|r| within(r.single_sse, r.best_sse))
        .count();
    let worst = rows
        .iter()
        .filter_map(|r| Some(r.default_sse? / r.best_sse?))
        .fold(1.0, f64::max);
    let nk_rows: Vec<&Row> = rows.iter().filter(|r| r.n_sse.is_some()).collect();
    let nk_worse = nk_rows
        .iter()
        .filter(|r| match (r.nk_sse, r.n_sse) {
            (Some(a), Some(b)) => a > b * (1.0 + 1e-9),
            _ => true,
        })
        .count();
    let unreported = rows.iter().filter(|r| r.collapsed_unreported).count();
    let hundred: Vec<&Row> = rows
        .iter()
        .filter(|r| (150..=200).contains(&r.n_points))
        .collect();
    let med = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(f64::NAN) * 1e3
    };
    println!(
        "default within 0.5% of the 256-start best: {nd}/{n} ({:.1}%); single start: {ns}/{n} ({:.1}%); worst default/best {:.4}",
        100.0 * nd as f64 / n as f64,
        100.0 * ns as f64 / n as f64,
        worst
    );
    println!(
        "n + ik worse than real n: {nk_worse}/{}; collapsed lobes without a warning: {unreported}",
        nk_rows.len()
    );
    // The work of the default fits, which the load does not change.
    let (iterations, evals) = rows.iter().fold((0, 0), |(i, e), r| {
        (i + r.default_work.0, e + r.default_work.1)
    });
    println!("default fits in all: {iterations} iterations, {evals} model evaluations");
    let demo: Vec<&Row> = rows.iter().filter(|r| r.name.starts_with("demo")).collect();
    let np = {
        let mut v: Vec<usize> = demo.iter().map(|r| r.n_points).collect();
        v.sort_unstable();
        v.get(v.len() / 2).copied().unwrap_or(0)
    };
    println!(
        "demo curves (median {np} points), default fit median: {:.3} ms (single start {:.3} ms) over {} fits",
        med(&mut demo.iter().map(|r| r.default_s).collect()),
        med(&mut demo.iter().map(|r| r.single_s).collect()),
        demo.len()
    );
    println!(
        "single-lobe default fit, median: {:.3} ms (single start {:.3} ms) over {} curves of 150-200 points",
        med(&mut hundred
            .iter()
            .filter(|r| !r.class.contains('+'))
            .map(|r| r.default_s)
            .collect()),
        med(&mut hundred
            .iter()
            .filter(|r| !r.class.contains('+'))
            .map(|r| r.single_s)
            .collect()),
        hundred.iter().filter(|r| !r.class.contains('+')).count()
    );
}
