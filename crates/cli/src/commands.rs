//! The commands other than `plot`.

use std::io::Write;
use std::path::Path;

use serde::Serialize;
use serde_json::{Value, json};
use specula_analysis::{
    BatchControl, Choice, CurveData, Derived, FitConfig, FitRequest, FitWarning, FresnelSpec,
    ModelSet, ModelSpec, ParamLimits, ResidualScale, SearchSummary, Uncertainty,
    comparison_from_fits, fit_curves, fit_curves_models, fit_joint_groups, pair_sp,
};
use specula_analysis::{
    MaterialComparison, MaterialPoints, MaterialSharing, compare_material, fit_material,
};
use specula_brdf::{Model, ModelParams};
use specula_data::{Dataset, SampleIdx, Selection};

use crate::input::{
    Filtered, NeedLambda, apply_filters, assumed_lambda_note, load_with, param_limits, select,
};
use crate::{CliError, CompareArgs, ConvertArgs, DemoArgs, EvalArgs, FitArgs, FitOpts, ReadArgs};

/// Version of the JSON documents the CLI writes (`docs/cli.md`).
pub const SCHEMA_VERSION: u32 = 1;

/// Reads a dataset with the reading options (see [`crate::input::load_with`]).
pub fn load(
    path: &Path,
    read: &ReadArgs,
    default_lambda: Option<f64>,
) -> Result<Dataset, CliError> {
    Ok(load_with(path, read, default_lambda, NeedLambda::Required)?.ds)
}

impl FitOpts {
    /// The request of these options for `models`, with the limits of `--bound` / `--fix`
    /// checked against the models' parameters; and notes for stderr.
    pub fn request(&self, models: &[ModelSet]) -> Result<(FitRequest, Vec<String>), CliError> {
        let mut req = FitRequest {
            models: models.to_vec(),
            normalization: self.normalization,
            fresnel: self.fresnel,
            shadowing: self.shadowing,
            scale: if self.linear {
                ResidualScale::Linear
            } else {
                ResidualScale::Log
            },
            weighted: !self.unweighted,
            starts: match self.starts {
                Some(0) => return Err(CliError::Input("--starts must be at least 1".into())),
                Some(n) => n,
                None => 0,
            },
            single_start: self.single_start,
            limits: ParamLimits::default(),
            filter: self.filter.point_filter()?,
            // --response-omega-r-sr is set on the config below (with its node counts).
            response: None,
        };
        let specs = req.specs().map_err(CliError::Input)?;
        let (limits, notes) = param_limits(&self.bound, &self.fix, &specs)?;
        req.limits = limits;
        Ok((req, notes))
    }
}

/// The model specs and the fit configuration of a request, and the notes for stderr.
pub fn resolve(
    opts: &FitOpts,
    models: &[ModelSet],
) -> Result<(Vec<ModelSpec>, FitConfig, Vec<String>), CliError> {
    let (req, notes) = opts.request(models)?;
    let (specs, mut cfg) = req.resolve().map_err(CliError::Input)?;
    cfg.response = opts
        .response_omega_r_sr
        .map(|o| response_spec(o, &opts.response_rule, "--response-omega-r-sr"))
        .transpose()?;
    Ok((specs, cfg, notes))
}

/// The response of Ω_r `omega_r_sr` and the beam and rule of `rule`, checked
/// (specula-brdf's `Response::new`); the error names `flag`'s constants.
fn response_spec(
    omega_r_sr: f64,
    rule: &crate::ResponseRuleArgs,
    flag: &str,
) -> Result<specula_brdf::ResponseSpec, CliError> {
    let [radial, azimuthal] = rule.response_nodes[..] else {
        return Err(CliError::Input(
            "--response-nodes: give two counts, RADIAL,AZIMUTHAL (e.g. 3,8)".into(),
        ));
    };
    let spec = specula_brdf::ResponseSpec {
        omega_r_sr,
        beam_divergence_deg: rule.beam_divergence_deg,
        radial_nodes: radial,
        azimuthal_nodes: azimuthal,
    };
    specula_brdf::Response::new(spec).map_err(|e| {
        CliError::Input(format!(
            "{flag} / --beam-divergence-deg / --response-nodes: {e}"
        ))
    })?;
    Ok(spec)
}

/// The lines after a fit's report: the parameters' uncertainties split (see
/// [`uncertainty_lines`]), the derived quantities (`derived: ρs·F(0°) = v ± se`, with
/// `(stat a, sys b)` when the systematic part is characterised), how the search went, then
/// every warning.
fn search_and_warnings(
    uncertainty: &Uncertainty,
    derived: &[Derived],
    search: &SearchSummary,
    warnings: &[FitWarning],
) -> String {
    let mut s = uncertainty_lines(uncertainty);
    for d in derived {
        let lobe = d.name.trim_end_matches("_f0").replace("rho_s", "ρs");
        s.push_str(&format!("derived: {lobe}·F(0°) = {:.6e}", d.value));
        match d.stderr {
            Some(e) => s.push_str(&format!(" ± {e:.2e}")),
            None => s.push_str(" (no standard error)"),
        }
        if let (Some(a), Some(b)) = (d.stderr_statistical, d.stderr_systematic) {
            s.push_str(&format!(" (stat {a:.2e}, sys {b:.2e})"));
        }
        s.push('\n');
    }
    s.push_str(&search.line().map_or(String::new(), |l| l + "\n"));
    for w in warnings {
        s.push_str(&format!("warning: {w}\n"));
    }
    s
}

/// The `[[Uncertainty]]` block: each free parameter's statistical, systematic and combined
/// standard uncertainty and the expanded U = k·u_c, then the curves' shared shifts; `—` and
/// a note where the systematic part is not characterised (no run-shared uncertainty).
fn uncertainty_lines(u: &Uncertainty) -> String {
    if u.params.is_empty() {
        return String::new();
    }
    let k = u.coverage_factor;
    let mut s = if u.shared_component {
        format!("[[Uncertainty]] (standard uncertainties; expanded U = k·u_c, k = {k}, ~95 %)\n")
    } else {
        "[[Uncertainty]] (statistical only: the systematic part is not characterised — no \
         run-shared uncertainty sigma_run)\n"
            .to_string()
    };
    let e = |v: Option<f64>| v.map_or("—".to_string(), |v| format!("{v:.4e}"));
    let width = u.params.iter().map(|p| p.name.len()).max().unwrap_or(0) + 1;
    for p in &u.params {
        let label = format!("{}:", p.name);
        s.push_str(&format!(
            "    {label:<width$}  stat {}  sys {}  combined {}  U {}\n",
            e(p.statistical),
            e(p.systematic),
            e(p.combined),
            e(p.expanded)
        ));
    }
    if !u.shared_shift.is_empty() {
        let shifts: Vec<String> = u.shared_shift.iter().map(|b| format!("{b:+.3}")).collect();
        s.push_str(&format!(
            "    shared shift (units of u_run, per curve): {}\n",
            shifts.join(", ")
        ));
    }
    s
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
    if a.response {
        cfg.response = Some(response_spec(
            cfg.instrument.omega_r_sr,
            &a.response_rule,
            "--response",
        )?);
    }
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
    let ds = load(&a.input, &a.read, None)?;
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

/// Whether every model of `specs` gives the same values at every λ (no Rakić table).
fn lambda_free(specs: &[ModelSpec]) -> NeedLambda {
    if specs
        .iter()
        .all(|s| s.fresnel != FresnelSpec::AluminiumRakic)
    {
        NeedLambda::Placeholder
    } else {
        NeedLambda::Required
    }
}

/// Reads, selects and filters the curves of a fit or a comparison; then prints `notes` and
/// the placeholder-λ note on stderr (after every check, so that bad input gets one line).
fn fit_input(
    file: &Path,
    select_args: &crate::SelectionArgs,
    opts: &FitOpts,
    specs: &[ModelSpec],
    notes: &[String],
) -> Result<(Vec<CurveData>, Filtered, Option<f64>), CliError> {
    let loaded = load_with(
        file,
        &select_args.read,
        select_args.wavelength,
        lambda_free(specs),
    )?;
    let mut cs = select(&loaded.ds, file, &select_args.read, select_args.wavelength)?;
    let filtered = apply_filters(&mut cs, &opts.filter)?;
    if let Some(l) = loaded.assumed_lambda_nm {
        eprintln!("{}", assumed_lambda_note(file, l));
    }
    for n in notes {
        eprintln!("{n}");
    }
    Ok((cs, filtered, loaded.assumed_lambda_nm))
}

pub fn fit(a: &FitArgs) -> Result<(), CliError> {
    let (specs, cfg, notes) = resolve(&a.opts, &[ModelSet::One(a.distribution)])?;
    let [spec] = specs[..] else {
        return Err(CliError::Internal(format!(
            "--distribution {}: {} models, not one",
            a.distribution,
            specs.len()
        )));
    };
    if a.material {
        return fit_material_cmd(a, &spec, &cfg, &notes);
    }
    let (cs, filtered, assumed) = fit_input(&a.file, &a.select, &a.opts, &[spec], &notes)?;
    if a.joint {
        return fit_joint_cmd(a, &cs, &spec, &cfg, &filtered, assumed);
    }
    let out = run_with_progress(cs.len(), "fitting", |c| fit_curves(&cs, &spec, &cfg, c));
    let mut fits = Vec::new();
    let mut failures = Vec::new();
    for (i, (c, r)) in cs.iter().zip(&out.results).enumerate() {
        match r {
            Some(Ok(f)) => fits.push((i, f.clone())),
            Some(Err(e)) => failures.push((i, c.id.clone(), e.to_string())),
            None => failures.push((i, c.id.clone(), "cancelled".into())),
        }
    }
    if a.opts.json {
        let ids: Vec<_> = cs.iter().map(|c| &c.id).collect();
        print_json(&json!({
            "schema": "specula-fit",
            "version": SCHEMA_VERSION,
            "input": a.file.display().to_string(),
            "model": spec.name(),
            "spec": spec,
            "residuals": cfg.scale,
            "n_curves": cs.len(),
            "assumed_lambda_nm": assumed,
            "filters": filtered.json(&ids),
            "fits": fits.iter().map(|(_, f)| f).collect::<Vec<_>>(),
            "failures": failures.iter().map(|(_, id, e)| json!({"curve": id, "error": e})).collect::<Vec<_>>(),
        }))?;
    } else {
        let mut o = std::io::stdout().lock();
        for (i, f) in &fits {
            let _ = writeln!(
                o,
                "== {} — {} ({} residuals{}; {} points used, excluded: {}{})",
                f.id,
                f.model_name,
                f.scale.name(),
                if f.weighted {
                    ", σ-weighted"
                } else {
                    ", unweighted"
                },
                f.n_used,
                f.excluded,
                filtered
                    .curve_text(*i)
                    .map_or(String::new(), |t| format!("; filtered: {t}"))
            );
            let _ = writeln!(o, "{}", f.report);
            let _ = write!(
                o,
                "{}",
                search_and_warnings(&f.uncertainty, &f.derived, &f.search, &f.warnings)
            );
        }
        for (i, id, e) in &failures {
            let _ = writeln!(
                o,
                "== {id} — {}: FAILED: {e}{}",
                spec.name(),
                filtered
                    .curve_text(*i)
                    .map_or(String::new(), |t| format!(" (filtered: {t})"))
            );
        }
        if let Some(line) = filtered.summary() {
            let _ = writeln!(o, "{line}");
        }
        let _ = writeln!(o, "{} of {} fits converged", fits.len(), cs.len());
    }
    if fits.is_empty() {
        return Err(CliError::Internal(format!(
            "no fit converged ({} curves; first error: {})",
            cs.len(),
            failures.first().map_or("-", |f| f.2.as_str())
        )));
    }
    Ok(())
}

/// `specula fit --material`: each selected sample fitted as one material (every point, any
/// geometry) and, unless `--no-curves`, compared with its per-curve fits.
fn fit_material_cmd(
    a: &FitArgs,
    spec: &ModelSpec,
    cfg: &FitConfig,
    notes: &[String],
) -> Result<(), CliError> {
    let file = a.file.display();
    let sharing = MaterialSharing::parse(spec, a.share.as_deref().unwrap_or(""))
        .map_err(|e| CliError::Input(format!("--share: {e}")))?;
    let filter = a.opts.filter.point_filter()?;
    let read = &a.select.read;
    // A MERL file fitted alone (no curve fits, no θi, analyzer or sample selection): its
    // points straight from the grid, without dataset rows (a curve per cell).
    if a.no_curves && read.theta_i.is_none() && read.pol.is_none() && read.sample.is_none() {
        if let Some(mut m) = crate::input::open_merl(&a.file, read)? {
            if let Some(l) = a.select.wavelength {
                m.channels
                    .retain(|&c| (specula_data::merl::CHANNEL_LABEL_NM[c] - l).abs() < 1e-6);
                if m.channels.is_empty() {
                    return Err(CliError::Input(format!(
                        "{file}: no MERL channel at --wavelength {l} nm (red 700, green 546.1, \
                         blue 435.8)"
                    )));
                }
            }
            let (pts, _) = MaterialPoints::from_merl(&m.grid, &m.channels, &m.sample.id, &filter)
                .map_err(|e| CliError::Input(format!("{file}: {e}")))?;
            if pts.is_empty() {
                return Err(m.no_valid_cell());
            }
            drop(m);
            for n in notes {
                eprintln!("{n}");
            }
            let id = pts.sample.clone();
            let (done, failures) = match fit_material(&pts, spec, &sharing, cfg) {
                Ok(material) => (
                    vec![MaterialComparison {
                        material,
                        curves: Vec::new(),
                        rows: Vec::new(),
                        drift: None,
                    }],
                    Vec::new(),
                ),
                Err(e @ specula_analysis::AnalysisError::InvalidInput(_)) => {
                    return Err(CliError::Input(format!("{file}: sample {id}: {e}")));
                }
                Err(e) => (Vec::new(), vec![(id, e.to_string())]),
            };
            return print_material(a, spec, cfg, &sharing, None, &filter, &done, &failures);
        }
    }
    let loaded = load_with(
        &a.file,
        &a.select.read,
        a.select.wavelength,
        lambda_free(std::slice::from_ref(spec)),
    )?;
    let ds = &loaded.ds;
    // The selection's misses are reported as for the curve fits.
    select(ds, &a.file, &a.select.read, a.select.wavelength)?;
    let sel = Selection {
        sample: None,
        polarization: read.pol.map(|p| p.polarization()),
        lambda_nm: a.select.wavelength,
        theta_i_deg: read.theta_i,
    };
    let samples: Vec<SampleIdx> = match &read.sample {
        Some(id) => ds.sample_by_id(id).into_iter().collect(),
        None => ds.samples_present(),
    };
    if let Some(l) = loaded.assumed_lambda_nm {
        eprintln!("{}", assumed_lambda_note(&a.file, l));
    }
    for n in notes {
        eprintln!("{n}");
    }
    let mut done = Vec::new();
    let mut failures = Vec::new();
    for &s in &samples {
        let id = ds.samples()[s as usize].id.clone();
        let r = if a.no_curves {
            MaterialPoints::from_dataset(ds, s, &sel, &filter)
                .and_then(|(pts, _)| fit_material(&pts, spec, &sharing, cfg))
                .map(|material| MaterialComparison {
                    material,
                    curves: Vec::new(),
                    rows: Vec::new(),
                    drift: None,
                })
        } else {
            compare_material(ds, s, &sel, &filter, spec, &sharing, cfg)
        };
        match r {
            Ok(c) => done.push(c),
            Err(e @ specula_analysis::AnalysisError::InvalidInput(_)) => {
                return Err(CliError::Input(format!("{file}: sample {id}: {e}")));
            }
            Err(e) => failures.push((id, e.to_string())),
        }
    }
    print_material(
        a,
        spec,
        cfg,
        &sharing,
        loaded.assumed_lambda_nm,
        &filter,
        &done,
        &failures,
    )
}

/// The material fits' output: the `specula-fit-material` JSON, or the tables; an error when
/// none converged.
#[allow(clippy::too_many_arguments)]
fn print_material(
    a: &FitArgs,
    spec: &ModelSpec,
    cfg: &FitConfig,
    sharing: &MaterialSharing,
    assumed_lambda_nm: Option<f64>,
    filter: &specula_analysis::PointFilter,
    done: &[MaterialComparison],
    failures: &[(String, String)],
) -> Result<(), CliError> {
    let file = a.file.display();
    if a.opts.json {
        print_json(&json!({
            "schema": "specula-fit-material",
            "version": SCHEMA_VERSION,
            "input": file.to_string(),
            "model": spec.name(),
            "spec": spec,
            "residuals": cfg.scale,
            "sharing": sharing,
            "assumed_lambda_nm": assumed_lambda_nm,
            "filter": filter,
            "materials": done,
            "failures": failures.iter().map(|(id, e)| json!({"sample": id, "error": e})).collect::<Vec<_>>(),
        }))?;
    } else {
        let mut o = std::io::stdout().lock();
        for c in done {
            let _ = write!(
                o,
                "{}",
                if a.no_curves {
                    c.material.table()
                } else {
                    c.table()
                }
            );
        }
        for (id, e) in failures {
            let _ = writeln!(o, "== material {id} — {}: FAILED: {e}", spec.name());
        }
    }
    if done.is_empty() {
        return Err(CliError::Internal(format!(
            "no material fit converged (first error: {})",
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
    filtered: &Filtered,
    assumed: Option<f64>,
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
        let ids: Vec<_> = cs.iter().map(|c| &c.id).collect();
        print_json(&json!({
            "schema": "specula-fit-joint",
            "version": SCHEMA_VERSION,
            "input": a.file.display().to_string(),
            "model": spec.name(),
            "spec": spec,
            "residuals": cfg.scale,
            "assumed_lambda_nm": assumed,
            "filters": filtered.json(&ids),
            "fits": fits,
            "failures": failures.iter().map(|(id, e)| json!({"curve": id, "error": e})).collect::<Vec<_>>(),
        }))?;
    } else {
        let mut o = std::io::stdout().lock();
        for f in &fits {
            let _ = writeln!(o, "== joint s+p {} — {}", f.ids[0], f.model_name);
            let _ = writeln!(o, "{}", f.report);
            let _ = write!(
                o,
                "{}",
                search_and_warnings(&f.uncertainty, &f.derived, &f.search, &f.warnings)
            );
        }
        for (id, e) in &failures {
            let _ = writeln!(o, "== joint s+p {id}: FAILED: {e}");
        }
        if let Some(line) = filtered.summary() {
            let _ = writeln!(o, "{line}");
        }
    }
    if fits.is_empty() {
        return Err(CliError::Internal("no joint fit converged".into()));
    }
    Ok(())
}

pub fn compare(a: &CompareArgs) -> Result<(), CliError> {
    if a.distributions.is_empty() {
        return Err(CliError::Input("--distributions: none given".into()));
    }
    let (specs, cfg, notes) = resolve(&a.opts, &a.distributions)?;
    let (cs, filtered, assumed) = fit_input(&a.file, &a.select, &a.opts, &specs, &notes)?;
    let fits = run_with_progress(cs.len() * specs.len(), "comparing", |c| {
        fit_curves_models(&cs, &specs, &cfg, c)
    });
    let cmp = comparison_from_fits(&cs, &specs, &fits);
    if a.opts.json {
        let ids: Vec<_> = cs.iter().map(|c| &c.id).collect();
        print_json(&json!({
            "schema": "specula-compare",
            "version": SCHEMA_VERSION,
            "input": a.file.display().to_string(),
            "residuals": cfg.scale,
            "weighted": cfg.use_sigma,
            "assumed_lambda_nm": assumed,
            "filters": filtered.json(&ids),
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
            cfg.scale.name(),
            if cfg.use_sigma {
                "σ-weighted when σ is given"
            } else {
                "unweighted"
            }
        );
        if let Some(line) = filtered.summary() {
            let _ = writeln!(o, "{line}");
        }
        let _ = write!(o, "{}", cmp.table());
    }
    Ok(())
}

/// What a model file says besides the model: the λ and θi of the fit, when it is one.
#[derive(Debug, Clone, Copy, Default)]
pub struct ModelFileDefaults {
    pub lambda_nm: Option<f64>,
    pub theta_i_deg: Option<f64>,
    /// The fit document's `assumed_lambda_nm` (its file had no λ).
    pub lambda_assumed: bool,
}

/// The value of `key` in a fit's `id`, or in every one of its `ids` if they agree.
fn fit_id_value(fit: &Value, key: &str) -> Option<f64> {
    if let Some(v) = fit
        .get("id")
        .and_then(|id| id.get(key))
        .and_then(Value::as_f64)
    {
        return Some(v);
    }
    let ids = fit.get("ids")?.as_array()?;
    let vals: Vec<f64> = ids
        .iter()
        .map(|id| id.get(key).and_then(Value::as_f64))
        .collect::<Option<_>>()?;
    let first = *vals.first()?;
    vals.iter().all(|&v| v == first).then_some(first)
}

/// Reads a model file: `fit --json` output (`fits[index].params`), one fit object
/// (`params`), or bare [`ModelParams`]; with the fit's λ and θi (from its `id`).
pub fn read_model(path: &Path, index: usize) -> Result<(Model, ModelFileDefaults), CliError> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path)
        .map_err(|e| CliError::Input(format!("{name}: cannot read: {e}")))?;
    let v: Value = serde_json::from_str(&text)
        .map_err(|e| CliError::Input(format!("{name}:{}:{}: {e}", e.line(), e.column())))?;
    let mut d = ModelFileDefaults::default();
    let fit = if let Some(fits) = v.get("fits").and_then(Value::as_array) {
        d.lambda_assumed = v.get("assumed_lambda_nm").is_some_and(|a| !a.is_null());
        Some(
            fits.get(index)
                .filter(|f| f.get("params").is_some())
                .ok_or_else(|| {
                    CliError::Input(format!(
                        "{name}: no fit {index} with \"params\" ({} fits in the file)",
                        fits.len()
                    ))
                })?,
        )
    } else if v.get("params").is_some() {
        Some(&v)
    } else {
        None
    };
    let params = match fit {
        Some(f) => {
            d.lambda_nm = fit_id_value(f, "lambda_nm");
            d.theta_i_deg = fit_id_value(f, "theta_i_deg");
            f["params"].clone()
        }
        None => v.clone(),
    };
    let p: ModelParams = serde_json::from_value(params)
        .map_err(|e| CliError::Input(format!("{name}: not a model: {e}")))?;
    let model =
        Model::new(p).map_err(|e| CliError::Input(format!("{name}: invalid model: {e}")))?;
    Ok((model, d))
}

pub fn eval(a: &EvalArgs) -> Result<(), CliError> {
    let (model, d) = read_model(&a.model, a.index)?;
    let name = a.model.display();
    let lambda = match (a.wavelength, d.lambda_nm) {
        (Some(l), _) => l,
        (None, Some(l)) => {
            eprintln!(
                "{name}: λ = {l} nm, the fit's{}",
                if d.lambda_assumed {
                    " (assumed: its data had no wavelength)"
                } else {
                    ""
                }
            );
            l
        }
        (None, None) => {
            return Err(CliError::Input(format!(
                "{name}: the model file records no wavelength: give --wavelength NM"
            )));
        }
    };
    let theta_i = match (a.theta_i, d.theta_i_deg) {
        (Some(t), _) => t,
        (None, Some(t)) => {
            eprintln!("{name}: θi = {t}°, the fit's");
            t
        }
        (None, None) => {
            return Err(CliError::Input(format!(
                "{name}: the model file records no θi: give --theta-i DEG"
            )));
        }
    };
    let pol = a.pol.polarization();
    let mut rows = Vec::with_capacity(a.theta_r.len());
    for &tr in &a.theta_r {
        let f = model
            .eval_in_plane(theta_i, tr, lambda, pol)
            .map_err(|e| CliError::Input(format!("θi {theta_i}°, θr {tr}°, λ {lambda} nm: {e}")))?;
        rows.push((tr, f));
    }
    if a.json {
        print_json(&json!({
            "schema": "specula-eval",
            "version": SCHEMA_VERSION,
            "model": model.params(),
            "theta_i_deg": theta_i,
            "lambda_nm": lambda,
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

#[cfg(test)]
mod tests {
    use super::*;
    use specula_analysis::ParamUncertainty;

    fn param(name: &str, stat: f64, sys: Option<f64>) -> ParamUncertainty {
        let combined = sys.map(|s| (stat * stat + s * s).sqrt());
        ParamUncertainty {
            name: name.into(),
            statistical: Some(stat),
            systematic: sys,
            combined,
            expanded: combined.map(|c| 2.0 * c),
        }
    }

    #[test]
    fn the_uncertainty_block_splits_or_says_not_characterised() {
        let with = Uncertainty {
            shared_component: true,
            params: vec![param("rho_s", 3e-3, Some(4e-3))],
            shared_shift: vec![0.25],
            ..Uncertainty::default()
        };
        assert_eq!(
            uncertainty_lines(&with),
            "[[Uncertainty]] (standard uncertainties; expanded U = k·u_c, k = 2, ~95 %)\n    \
             rho_s:  stat 3.0000e-3  sys 4.0000e-3  combined 5.0000e-3  U 1.0000e-2\n    \
             shared shift (units of u_run, per curve): +0.250\n"
        );
        let without = Uncertainty {
            params: vec![param("m", 1e-4, None)],
            ..Uncertainty::default()
        };
        let text = uncertainty_lines(&without);
        assert!(text.contains("not characterised"), "{text}");
        assert!(
            text.ends_with("m:  stat 1.0000e-4  sys —  combined —  U —\n"),
            "{text}"
        );
        assert_eq!(uncertainty_lines(&Uncertainty::default()), "");
    }
}
