//! The commands other than `plot`.

use std::io::Write;
use std::path::Path;

use serde::Serialize;
use serde_json::{Value, json};
use specula_analysis::{
    BatchControl, CurveData, FitConfig, FresnelSpec, ModelSpec, ResidualScale,
    comparison_from_fits, curves, fit_curves, fit_curves_models, fit_joint_groups, pair_sp,
};
use specula_brdf::{Distribution, Model, ModelParams, Normalization};
use specula_data::{Dataset, Selection};
use specula_fit::MultiStart;

use crate::{
    CliError, CompareArgs, ConvertArgs, DemoArgs, EvalArgs, FitArgs, FitOpts, FresnelArg, NormArg,
    SelectionArgs,
};

/// Version of the JSON documents the CLI writes (`docs/cli.md`).
pub const SCHEMA_VERSION: u32 = 1;

/// Reads a dataset; warnings go to stderr as one summary line.
pub fn load(path: &Path) -> Result<Dataset, CliError> {
    let report = specula_data::read_path(path, None)?;
    if report.total_warnings() > 0 {
        eprintln!("{}: {}", path.display(), report.summary());
    }
    Ok(report.dataset)
}

/// The curves selected by the arguments; an empty selection is bad input.
pub fn select(ds: &Dataset, file: &Path, sel: &SelectionArgs) -> Result<Vec<CurveData>, CliError> {
    let sample = match &sel.sample {
        None => None,
        Some(id) => Some(ds.sample_by_id(id).ok_or_else(|| {
            let ids: Vec<&str> = ds.samples().iter().map(|s| s.id.as_str()).collect();
            CliError::Input(format!(
                "{}: no sample {id:?} (samples: {})",
                file.display(),
                ids.join(", ")
            ))
        })?),
    };
    let selection = Selection {
        sample,
        polarization: sel.pol.map(|p| p.pol()),
        lambda_nm: sel.wavelength,
        theta_i_deg: sel.theta_i,
    };
    let cs = curves(ds, &selection);
    if cs.is_empty() {
        return Err(CliError::Input(format!(
            "{}: no curve matches the selection (sample {}, pol {}, λ {}, θi {})",
            file.display(),
            sel.sample.as_deref().unwrap_or("any"),
            sel.pol.map_or("any", |p| p.pol().name()),
            sel.wavelength.map_or("any".into(), |v| format!("{v} nm")),
            sel.theta_i.map_or("any".into(), |v| format!("{v}°")),
        )));
    }
    Ok(cs)
}

fn normalization(n: NormArg) -> Normalization {
    match n {
        NormArg::Paper => Normalization::Paper,
        NormArg::Standard => Normalization::Microfacet,
    }
}

fn fresnel(f: FresnelArg) -> FresnelSpec {
    match f {
        FresnelArg::N => FresnelSpec::RealN,
        FresnelArg::Nk => FresnelSpec::ComplexNk,
        FresnelArg::AlRakic => FresnelSpec::AluminiumRakic,
    }
}

/// The model spec named `name` (`beckmann`, `paper-exp`, `scatmech-exp`, `ggx`, `mix`).
pub fn spec_named(name: &str, opts: &FitOpts) -> Result<ModelSpec, CliError> {
    let base = ModelSpec::named(name).ok_or_else(|| {
        CliError::Input(format!(
            "unknown distribution {name:?} (beckmann, paper-exp, scatmech-exp, ggx, mix)"
        ))
    })?;
    Ok(base
        .with_normalization(normalization(opts.normalization))
        .with_fresnel(fresnel(opts.fresnel)))
}

/// The fit configuration of the options.
pub fn config(opts: &FitOpts) -> Result<FitConfig, CliError> {
    let mut cfg = FitConfig {
        scale: if opts.linear {
            ResidualScale::Linear
        } else {
            ResidualScale::Log
        },
        use_sigma: !opts.unweighted,
        ..FitConfig::default()
    };
    if opts.starts == 0 {
        return Err(CliError::Input("--starts must be at least 1".into()));
    }
    if opts.starts > 1 {
        cfg.options.multistart = Some(MultiStart::new(opts.starts, 0x5EED));
    }
    Ok(cfg)
}

/// A progress bar on stderr for batches of more than a few fits (hidden when stderr is not
/// a terminal).
pub struct Progress {
    bar: indicatif::ProgressBar,
}

impl Progress {
    pub fn new(total: usize, what: &str) -> Self {
        let bar = if total >= 16 {
            indicatif::ProgressBar::new(total as u64)
        } else {
            indicatif::ProgressBar::hidden()
        };
        if let Ok(style) = indicatif::ProgressStyle::with_template(
            "{msg} {bar:40} {pos}/{len} [{elapsed_precise} < {eta_precise}]",
        ) {
            bar.set_style(style);
        }
        bar.set_message(what.to_string());
        Self { bar }
    }
    pub fn update(&self, done: usize) {
        self.bar.set_position(done as u64);
    }
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

fn print_json<T: Serialize>(v: &T) -> Result<(), CliError> {
    let s = serde_json::to_string_pretty(v)
        .map_err(|e| CliError::Internal(format!("cannot serialize the output: {e}")))?;
    let mut out = std::io::stdout().lock();
    writeln!(out, "{s}").map_err(|e| CliError::Internal(format!("cannot write stdout: {e}")))
}

pub fn demo(a: &DemoArgs) -> Result<(), CliError> {
    let mut cfg = specula_demo::DemoConfig::default();
    if let Some(l) = &a.wavelengths {
        if l.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
            return Err(CliError::Input("--wavelengths: values must be > 0".into()));
        }
        cfg.plan.wavelengths_nm = specula_protocol::Steps::List(l.clone());
    }
    if let Some(t) = &a.theta_i {
        if t.iter()
            .any(|v| !(v.is_finite() && (0.0..90.0).contains(v)))
        {
            return Err(CliError::Input(
                "--theta-i: values must be in [0, 90)".into(),
            ));
        }
        cfg.plan.theta_i_deg = specula_protocol::Steps::List(t.clone());
    }
    if let Some(ids) = &a.samples {
        let mut chosen = Vec::new();
        for id in ids {
            match specula_demo::SAMPLES.iter().find(|s| s.id == id) {
                Some(s) => chosen.push(*s),
                None => {
                    return Err(CliError::Input(format!(
                        "--samples: no demo sample {id:?} (1#, 2#, 3#, 4#)"
                    )));
                }
            }
        }
        cfg.samples = chosen;
    }
    if let Some(seed) = a.seed {
        cfg.seed = seed;
    }
    cfg.noise = !a.no_noise;
    let ds = specula_demo::generate(&cfg).map_err(|e| CliError::Input(e.to_string()))?;
    specula_data::write_path(&ds, &a.out, None)?;
    eprintln!(
        "{}: {} points, {} samples, {} curves",
        a.out.display(),
        ds.len(),
        ds.samples().len(),
        ds.curve_count()
    );
    Ok(())
}

pub fn convert(a: &ConvertArgs) -> Result<(), CliError> {
    let ds = load(&a.input)?;
    specula_data::write_path(&ds, &a.output, None)?;
    eprintln!(
        "{} -> {}: {} points",
        a.input.display(),
        a.output.display(),
        ds.len()
    );
    Ok(())
}

fn run_with_progress<T>(total: usize, what: &str, f: impl FnOnce(&BatchControl<'_>) -> T) -> T {
    let bar = Progress::new(total, what);
    let progress = |done: usize, _total: usize| bar.update(done);
    let out = f(&BatchControl::none().with_progress(&progress));
    bar.finish();
    out
}

pub fn fit(a: &FitArgs) -> Result<(), CliError> {
    let ds = load(&a.file)?;
    let cs = select(&ds, &a.file, &a.select)?;
    let spec = spec_named(&a.distribution, &a.opts)?;
    let cfg = config(&a.opts)?;
    if a.joint {
        return fit_joint_cmd(a, &cs, &spec, &cfg);
    }
    let out = run_with_progress(cs.len(), "fitting", |c| fit_curves(&cs, &spec, &cfg, c));
    let mut fits = Vec::new();
    let mut failures = Vec::new();
    for (c, r) in cs.iter().zip(&out.results) {
        match r {
            Some(Ok(f)) => fits.push(f.clone()),
            Some(Err(e)) => failures.push((c.id.clone(), e.to_string())),
            None => failures.push((c.id.clone(), "cancelled".into())),
        }
    }
    if a.opts.json {
        print_json(&json!({
            "schema": "specula-fit",
            "version": SCHEMA_VERSION,
            "input": a.file.display().to_string(),
            "model": spec.name(),
            "spec": spec,
            "residuals": cfg.scale,
            "n_curves": cs.len(),
            "fits": fits,
            "failures": failures.iter().map(|(id, e)| json!({"curve": id, "error": e})).collect::<Vec<_>>(),
        }))?;
    } else {
        let mut o = std::io::stdout().lock();
        for f in &fits {
            let _ = writeln!(
                o,
                "== {} — {} ({} residuals{}; {} points used, excluded: {})",
                f.id,
                f.model_name,
                match f.scale {
                    ResidualScale::Log => "log",
                    ResidualScale::Linear => "linear",
                },
                if f.weighted {
                    ", σ-weighted"
                } else {
                    ", unweighted"
                },
                f.n_used,
                f.excluded
            );
            let _ = writeln!(o, "{}", f.report);
        }
        for (id, e) in &failures {
            let _ = writeln!(o, "== {id} — {}: FAILED: {e}", spec.name());
        }
        let _ = writeln!(o, "{} of {} fits converged", fits.len(), cs.len());
    }
    if fits.is_empty() {
        return Err(CliError::Internal(format!(
            "no fit converged ({} curves; first error: {})",
            cs.len(),
            failures.first().map_or("-", |f| f.1.as_str())
        )));
    }
    Ok(())
}

fn fit_joint_cmd(
    a: &FitArgs,
    cs: &[CurveData],
    spec: &ModelSpec,
    cfg: &FitConfig,
) -> Result<(), CliError> {
    let groups = pair_sp(cs);
    if groups.is_empty() {
        return Err(CliError::Input(format!(
            "{}: --joint needs s and p curves of the same sample, λ and θi",
            a.file.display()
        )));
    }
    let out = run_with_progress(groups.len(), "joint fits", |c| {
        fit_joint_groups(&groups, spec, cfg, c)
    });
    let mut fits = Vec::new();
    let mut failures = Vec::new();
    for (g, r) in groups.iter().zip(&out.results) {
        match r {
            Some(Ok(f)) => fits.push(f.clone()),
            Some(Err(e)) => failures.push((g[0].id.clone(), e.to_string())),
            None => failures.push((g[0].id.clone(), "cancelled".into())),
        }
    }
    if a.opts.json {
        print_json(&json!({
            "schema": "specula-fit-joint",
            "version": SCHEMA_VERSION,
            "input": a.file.display().to_string(),
            "model": spec.name(),
            "spec": spec,
            "residuals": cfg.scale,
            "fits": fits,
            "failures": failures.iter().map(|(id, e)| json!({"curve": id, "error": e})).collect::<Vec<_>>(),
        }))?;
    } else {
        let mut o = std::io::stdout().lock();
        for f in &fits {
            let _ = writeln!(o, "== joint s+p {} — {}", f.ids[0], f.model_name);
            let _ = writeln!(o, "{}", f.report);
        }
        for (id, e) in &failures {
            let _ = writeln!(o, "== joint s+p {id}: FAILED: {e}");
        }
    }
    if fits.is_empty() {
        return Err(CliError::Internal("no joint fit converged".into()));
    }
    Ok(())
}

/// The specs of `--distributions`.
pub fn specs_named(names: &[String], opts: &FitOpts) -> Result<Vec<ModelSpec>, CliError> {
    let mut out = Vec::new();
    for n in names {
        if n == "all" {
            for d in Distribution::ALL {
                out.push(spec_named(
                    specula_analysis::distribution_short_name(d),
                    opts,
                )?);
            }
            out.push(spec_named("mix", opts)?);
        } else {
            out.push(spec_named(n, opts)?);
        }
    }
    out.dedup();
    if out.is_empty() {
        return Err(CliError::Input("--distributions: none given".into()));
    }
    Ok(out)
}

pub fn compare(a: &CompareArgs) -> Result<(), CliError> {
    let ds = load(&a.file)?;
    let cs = select(&ds, &a.file, &a.select)?;
    let specs = specs_named(&a.distributions, &a.opts)?;
    let cfg = config(&a.opts)?;
    let fits = run_with_progress(cs.len() * specs.len(), "comparing", |c| {
        fit_curves_models(&cs, &specs, &cfg, c)
    });
    let cmp = comparison_from_fits(&cs, &specs, &fits);
    if a.opts.json {
        print_json(&json!({
            "schema": "specula-compare",
            "version": SCHEMA_VERSION,
            "input": a.file.display().to_string(),
            "residuals": cfg.scale,
            "weighted": cfg.use_sigma,
            "comparison": cmp,
        }))?;
    } else {
        let mut o = std::io::stdout().lock();
        let _ = writeln!(
            o,
            "{}: {} curves × {} models, {} residuals, {}; Σ over curves where every model converged",
            a.file.display(),
            cs.len(),
            specs.len(),
            match cfg.scale {
                ResidualScale::Log => "log",
                ResidualScale::Linear => "linear",
            },
            if cfg.use_sigma {
                "σ-weighted when σ is given"
            } else {
                "unweighted"
            }
        );
        let _ = write!(o, "{}", cmp.table());
    }
    Ok(())
}

/// Reads a model file: `fit --json` output (`fits[index].params`), one fit object
/// (`params`), or bare [`ModelParams`].
pub fn read_model(path: &Path, index: usize) -> Result<Model, CliError> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path)
        .map_err(|e| CliError::Input(format!("{name}: cannot read: {e}")))?;
    let v: Value = serde_json::from_str(&text)
        .map_err(|e| CliError::Input(format!("{name}:{}:{}: {e}", e.line(), e.column())))?;
    let params = if let Some(fits) = v.get("fits").and_then(Value::as_array) {
        fits.get(index)
            .and_then(|f| f.get("params"))
            .cloned()
            .ok_or_else(|| {
                CliError::Input(format!(
                    "{name}: no fit {index} with \"params\" ({} fits in the file)",
                    fits.len()
                ))
            })?
    } else if let Some(p) = v.get("params") {
        p.clone()
    } else {
        v
    };
    let p: ModelParams = serde_json::from_value(params)
        .map_err(|e| CliError::Input(format!("{name}: not a model: {e}")))?;
    Model::new(p).map_err(|e| CliError::Input(format!("{name}: invalid model: {e}")))
}

pub fn eval(a: &EvalArgs) -> Result<(), CliError> {
    let model = read_model(&a.model, a.index)?;
    let pol = a.pol.pol();
    let mut rows = Vec::with_capacity(a.theta_r.len());
    for &tr in &a.theta_r {
        let f = model
            .eval_in_plane(a.theta_i, tr, a.wavelength, pol)
            .map_err(|e| {
                CliError::Input(format!(
                    "θi {}°, θr {tr}°, λ {} nm: {e}",
                    a.theta_i, a.wavelength
                ))
            })?;
        rows.push((tr, f));
    }
    if a.json {
        print_json(&json!({
            "schema": "specula-eval",
            "version": SCHEMA_VERSION,
            "model": model.params(),
            "theta_i_deg": a.theta_i,
            "lambda_nm": a.wavelength,
            "polarization": pol,
            "points": rows.iter().map(|(tr, f)| json!({"theta_r_deg": tr, "brdf_sr": f})).collect::<Vec<_>>(),
        }))?;
    } else {
        let mut o = std::io::stdout().lock();
        let _ = writeln!(o, "theta_r_deg\tbrdf_sr");
        for (tr, f) in rows {
            let _ = writeln!(o, "{tr}\t{f:e}");
        }
    }
    Ok(())
}
