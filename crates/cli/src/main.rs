//! `specula` — the command line of Specula.
//!
//! ```text
//! specula demo    --out FILE [--wavelengths LIST] [--theta-i LIST] [--samples LIST] [--seed N] [--no-noise]
//! specula fit     FILE [reading] [selection] [filters] [--distribution|--lobes D] [model] [limits] [--joint] [--json] …
//! specula compare FILE [reading] [selection] [filters] [--distributions LIST|all|pairs|triples] [model] [limits] [--json] …
//! specula plot    FILE [reading] --figure 1|2|3|4|5 [--wavelength NM] --out fig.png|fig.svg
//! specula convert IN OUT [reading]
//! specula eval    --model MODEL.json [--theta-i DEG] --theta-r DEG[,DEG…] [--wavelength NM] [--pol s|p|unpolarized] [--json]
//! ```
//!
//! reading: `--columns MAPPING --lambda NM --angle-unit deg|rad --sample S --pol s|p|unpolarized
//! --theta-i DEG` (what a column file lacks; the last three also select). selection:
//! those and `--wavelength NM` (each optional; the curves matching all given ones). filters:
//! `--theta-r-max DEG --min-brdf V`. model: `--distribution beckmann|paper-exp|scatmech-exp|ggx|mix|A+B
//! --normalization paper|standard --fresnel n|nk|al-rakic --shadowing v-cavity|…` (specula-analysis's
//! `FitRequest`, whose enums give the names, the aliases and the errors' lists). limits: `--bound NAME=LO:HI
//! --fix NAME=VALUE` (repeatable). All in `docs/cli.md`.
//!
//! Exit status: 0 success; 2 bad input (one line on stderr, `file:line:col: what` where the
//! input has a place); 1 internal failure. The `--json` outputs are documented in
//! `docs/cli.md`.

mod commands;
mod input;
mod plot;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand, ValueEnum};
use specula_analysis::{
    FresnelChoice, ModelChoice, ModelSet, NormalizationChoice, PolarizationChoice, ShadowingChoice,
};

/// Why a command failed.
#[derive(Debug)]
pub enum CliError {
    /// Bad input: exit status 2.
    Input(String),
    /// Internal failure: exit status 1.
    Internal(String),
}

impl CliError {
    fn code(&self) -> u8 {
        match self {
            Self::Input(_) => 2,
            Self::Internal(_) => 1,
        }
    }
    fn message(&self) -> &str {
        match self {
            Self::Input(m) | Self::Internal(m) => m,
        }
    }
}

impl From<specula_data::DataError> for CliError {
    fn from(e: specula_data::DataError) -> Self {
        Self::Input(e.to_string())
    }
}

/// Specula: spectral polarized BRDF data, fits and model comparison.
#[derive(Debug, Parser)]
#[command(name = "specula", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Write the demo dataset (4 aluminium samples on the paper's grid); format by extension.
    Demo(DemoArgs),
    /// Fit a model to every selected curve.
    Fit(FitArgs),
    /// Compare distributions per curve, per sample × polarization and per sample.
    Compare(CompareArgs),
    /// Draw one of the paper's figures (PNG or SVG by extension).
    Plot(PlotArgs),
    /// Convert a dataset between formats (by extension).
    Convert(ConvertArgs),
    /// Evaluate a model file (as `fit --json` writes it) at given geometries.
    Eval(EvalArgs),
}

#[derive(Debug, Args)]
struct DemoArgs {
    /// Output file (.csv, .json, .txt, .bsdf).
    #[arg(long)]
    out: PathBuf,
    /// Wavelengths in nm, comma-separated (default: the paper's 1200–2400 step 5).
    #[arg(long, value_delimiter = ',')]
    wavelengths: Option<Vec<f64>>,
    /// Incidence angles in degrees, comma-separated (default: 5–75 step 5).
    #[arg(long = "theta-i", value_delimiter = ',')]
    theta_i: Option<Vec<f64>>,
    /// Samples to include, comma-separated ids (default: 1#,2#,3#,4#).
    #[arg(long, value_delimiter = ',')]
    samples: Option<Vec<String>>,
    /// Generator seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Store the generator's exact values (σ still reported).
    #[arg(long)]
    no_noise: bool,
    /// Measure through the instrument's response: every value averaged over the detector's
    /// circular aperture (the demo instrument's Ω_r = 1e-3 sr) and the beam's divergence
    /// (docs/demo-data.md). Off by default: the dataset as before.
    #[arg(long)]
    response: bool,
    #[command(flatten)]
    response_rule: ResponseRuleArgs,
}

/// The beam and the rule of the instrument's response (`demo --response`,
/// `fit --response-omega-r-sr`).
#[derive(Debug, Args, Clone)]
struct ResponseRuleArgs {
    /// The incident beam's divergence, the half-angle of its cone in degrees (with the
    /// response).
    #[arg(long, value_name = "DEG", default_value_t = 0.0)]
    beam_divergence_deg: f64,
    /// The response's quadrature per cone: RADIAL,AZIMUTHAL node counts (each 1–64).
    #[arg(
        long,
        value_name = "R,M",
        value_delimiter = ',',
        num_args = 1,
        default_value = "3,8"
    )]
    response_nodes: Vec<usize>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum AngleArg {
    /// Degrees.
    Deg,
    /// Radians.
    Rad,
}

/// How a file is read: what a column file lacks, and how its columns map to fields. Every
/// command that reads a dataset takes these. `--sample`, `--pol` and `--theta-i` are also
/// the selection of `fit` and `compare` (and the figure's choice in `plot`): a value given
/// there labels the rows the file leaves unlabelled and then selects the curves.
#[derive(Debug, Args, Clone, Default)]
struct ReadArgs {
    /// Column mapping for a column file, e.g. `theta_r=1,brdf=2` (1-based column numbers or
    /// header names, optionally `:deg`/`:rad`); only mapped columns are read, and the file is
    /// read as a column file.
    #[arg(long, value_name = "MAPPING")]
    columns: Option<String>,
    /// Wavelength, nm, of the rows a column file gives none (no λ column, no `# lambda`
    /// line); default `--wavelength`. For .bsdf and .astm files it replaces the file's own.
    #[arg(long, value_name = "NM")]
    lambda: Option<f64>,
    /// Unit of the angles of a column or ASTM file (a header unit, a mapping suffix or a
    /// `# angles =` line of the file still wins in a column file).
    #[arg(long = "angle-unit", value_enum)]
    angle_unit: Option<AngleArg>,
    /// Sample id (e.g. 1#): selects it; also the sample of a column file's unlabelled rows.
    #[arg(long)]
    sample: Option<String>,
    /// Analyzer: selects it; also the polarization of a column file's unlabelled rows
    /// (`u` and `none` are aliases of `unpolarized`).
    #[arg(long, value_enum)]
    pol: Option<PolarizationChoice>,
    /// Incidence angle θi, degrees: selects it (plot: the nearest present); also the θi of a
    /// column file's rows with none (no θi column, no `# theta_i` line).
    #[arg(long = "theta-i", value_name = "DEG")]
    theta_i: Option<f64>,
    /// The channels of a MERL `.binary` file to read as rows, e.g. `red` or `red,blue`
    /// (default all three; each is labelled with its λ, 700, 546.1 or 435.8 nm): every
    /// valid cell at its node directions, unpolarized, ~1.4 M rows per channel.
    #[arg(
        long = "merl-channel",
        value_enum,
        value_delimiter = ',',
        value_name = "CHANNEL"
    )]
    merl_channel: Vec<MerlChannel>,
    /// The wavelengths, nm, at which an RGL measured BSDF (`.bsdf` tensor file) is sampled,
    /// e.g. `1300,1800` (default every wavelength of the file; an RGB file's channels are
    /// 700, 546.1, 435.8): each at the file's θi nodes over θr 1.5°–88.5° by 3° × φr by 6°,
    /// unpolarized, 1800 rows per θi and λ.
    #[arg(long = "rgl-wavelength", value_delimiter = ',', value_name = "NM")]
    rgl_wavelength: Vec<f64>,
}

/// A MERL file's colour channel (`specula_data::merl::CHANNEL_NAMES`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum MerlChannel {
    Red,
    Green,
    Blue,
}

/// Points left out of the selected curves before fitting (counted in the output).
#[derive(Debug, Args, Clone, Default)]
struct FilterArgs {
    /// Drop the points with |θr| ≥ DEG.
    #[arg(long = "theta-r-max", value_name = "DEG")]
    theta_r_max: Option<f64>,
    /// Drop the points with BRDF < V, sr⁻¹ (e.g. just above an instrument floor written
    /// into the file: points exactly at V are kept).
    #[arg(long = "min-brdf", value_name = "V", allow_negative_numbers = true)]
    min_brdf: Option<f64>,
}

#[derive(Debug, Args, Clone)]
struct SelectionArgs {
    #[command(flatten)]
    read: ReadArgs,
    /// Wavelength, nm: selects it; also the default of `--lambda`.
    #[arg(long, value_name = "NM")]
    wavelength: Option<f64>,
}

#[derive(Debug, Args, Clone)]
struct FitOpts {
    /// Normalization of the specular lobe.
    #[arg(long, value_enum, default_value_t = NormalizationChoice::Paper)]
    normalization: NormalizationChoice,
    /// Refractive-index model in the Fresnel factor.
    #[arg(long, value_enum, default_value_t = FresnelChoice::N)]
    fresnel: FresnelChoice,
    /// Shadowing/masking G.
    #[arg(long, value_enum, default_value_t = ShadowingChoice::VCavity)]
    shadowing: ShadowingChoice,
    /// Linear residuals instead of log-space residuals.
    #[arg(long)]
    linear: bool,
    /// Ignore σ (unweighted fit).
    #[arg(long)]
    unweighted: bool,
    /// Levenberg–Marquardt starts of the global search (default 4, stopping early once
    /// two agree; a given N runs all N). 1: the estimate from the data and the nested
    /// models' optima only.
    #[arg(long)]
    starts: Option<usize>,
    /// One Levenberg–Marquardt run from the estimate only: no screen, no nested models.
    #[arg(long, conflicts_with = "starts")]
    single_start: bool,
    /// Bounds of a parameter, `NAME=LO:HI` (either side may be empty: `m=:0.3`, `n=1.2:`);
    /// repeatable. Names: rho_d, rho_s, m, rho_s2, m2, n, k, rms_height_nm.
    #[arg(long, value_name = "NAME=LO:HI")]
    bound: Vec<String>,
    /// Hold a parameter at a value, `NAME=VALUE` (not fitted, not counted free); repeatable.
    #[arg(long, value_name = "NAME=VALUE")]
    fix: Vec<String>,
    #[command(flatten)]
    filter: FilterArgs,
    /// Fit the model as the instrument measures it: averaged over a circular detector
    /// aperture of this solid angle, sr, and the beam's divergence (`--beam-divergence-deg`);
    /// docs/instrument-protocol.md, "The instrument's response". Default: the point model.
    #[arg(long, value_name = "SR")]
    response_omega_r_sr: Option<f64>,
    #[command(flatten)]
    response_rule: ResponseRuleArgs,
    /// Print JSON on stdout instead of text.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Args)]
struct FitArgs {
    /// Dataset file.
    file: PathBuf,
    #[command(flatten)]
    select: SelectionArgs,
    // The help lists the names of specula-analysis's `ModelChoice`.
    #[arg(
        long,
        visible_alias = "lobes",
        default_value = "beckmann",
        help = distribution_help()
    )]
    distribution: ModelChoice,
    /// Fit the s and p curves of each sample, λ and θi jointly (shared ρd, ρs, m, index).
    #[arg(long)]
    joint: bool,
    /// Fit each sample as one material: every selected point, in or out of the plane of
    /// incidence, with m shared and ρd, ρs and the index per wavelength band; then fit each
    /// in-plane curve alone and compare the per-curve m with the material m per θi.
    #[arg(long, conflicts_with = "joint")]
    material: bool,
    /// With --material: move parameters between shared and per band, `NAME=shared|band`,
    /// comma-separated (e.g. `rho_s=shared`).
    #[arg(long, value_name = "NAME=shared|band", requires = "material")]
    share: Option<String>,
    /// With --material: skip the per-curve fits and the comparison.
    #[arg(long, requires = "material")]
    no_curves: bool,
    #[command(flatten)]
    opts: FitOpts,
}

#[derive(Debug, Args)]
struct CompareArgs {
    /// Dataset file.
    file: PathBuf,
    #[command(flatten)]
    select: SelectionArgs,
    // The help lists the names of specula-analysis's `ModelSet`.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "beckmann,paper-exp",
        help = distributions_help()
    )]
    distributions: Vec<ModelSet>,
    #[command(flatten)]
    opts: FitOpts,
}

#[derive(Debug, Args)]
struct PlotArgs {
    /// Dataset file.
    file: PathBuf,
    /// The paper's figure number.
    #[arg(long, value_parser = clap::value_parser!(u8).range(1..=5))]
    figure: u8,
    #[command(flatten)]
    read: ReadArgs,
    /// Wavelength, nm (default: the figure's: 1550 for Figs. 1, 5; 1500 for Figs. 3, 4); also
    /// the default of `--lambda`.
    #[arg(long, value_name = "NM")]
    wavelength: Option<f64>,
    /// Output file: .png or .svg.
    #[arg(long)]
    out: PathBuf,
}

#[derive(Debug, Args)]
struct ConvertArgs {
    /// Input dataset.
    input: PathBuf,
    /// Output dataset (format by extension).
    output: PathBuf,
    #[command(flatten)]
    read: ReadArgs,
}

#[derive(Debug, Args)]
struct EvalArgs {
    /// Model file: the output of `fit --json` (its first fit), a fit object, or bare model
    /// parameters.
    #[arg(long)]
    model: PathBuf,
    /// Which fit of a `fit --json` file (0-based).
    #[arg(long, default_value_t = 0)]
    index: usize,
    /// Incidence angle θi, degrees (default: the θi of the fit, for a fit document).
    #[arg(long = "theta-i", allow_negative_numbers = true)]
    theta_i: Option<f64>,
    /// Reflection angles θr, degrees, comma-separated (signed; θr = θi is specular).
    #[arg(
        long = "theta-r",
        value_delimiter = ',',
        required = true,
        allow_hyphen_values = true
    )]
    theta_r: Vec<f64>,
    /// Wavelength, nm (default: the λ of the fit, `id.lambda_nm`, for a fit document).
    #[arg(long)]
    wavelength: Option<f64>,
    /// Analyzer (default: none; `u` and `none` are aliases of `unpolarized`).
    #[arg(long, value_enum, default_value_t = PolarizationChoice::Unpolarized)]
    pol: PolarizationChoice,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

/// `fit --distribution`'s help, the names from the request's enums.
fn distribution_help() -> String {
    format!("The model: {}", ModelChoice::names())
}

/// `compare --distributions`' help, the names from the request's enums.
fn distributions_help() -> String {
    format!(
        "Models to compare, comma-separated (default: the paper's beckmann,paper-exp): {}; \
         all = the four distributions and mix, pairs = the ten pairs a+b (a+a included), \
         triples = the twenty triples a+b+c (only when asked)",
        ModelChoice::names()
    )
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Demo(a) => commands::demo(&a),
        Command::Fit(a) => commands::fit(&a),
        Command::Compare(a) => commands::compare(&a),
        Command::Plot(a) => plot::plot(&a),
        Command::Convert(a) => commands::convert(&a),
        Command::Eval(a) => commands::eval(&a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{}", e.message());
            ExitCode::from(e.code())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use specula_analysis::FitRequest;

    fn compare_args(args: &[&str]) -> CompareArgs {
        let argv = ["specula", "compare", "data.csv"].iter().chain(args);
        match Cli::try_parse_from(argv).unwrap().command {
            Command::Compare(a) => a,
            other => panic!("{other:?}"),
        }
    }

    /// `specula compare`'s options and the page's fit controls (JSON) resolve to the same
    /// request, specs and configuration.
    #[test]
    fn the_command_line_and_the_page_s_json_make_the_same_request() {
        let a = compare_args(&[
            "--distributions",
            "ggx+beckmann,mix,paper-exponential,pairs",
            "--normalization",
            "standard",
            "--fresnel",
            "nk",
            "--shadowing",
            "unity",
            "--linear",
            "--unweighted",
            "--starts",
            "3",
            "--theta-r-max",
            "80",
            "--fix",
            "n=1.5",
        ]);
        let (cli, notes) = a.opts.request(&a.distributions).unwrap();
        assert!(notes.is_empty(), "{notes:?}");
        let page: FitRequest = serde_json::from_str(
            r#"{"models": ["ggx+beckmann", "mix", "paper-exp", "pairs"],
                "normalization": "standard", "fresnel": "nk", "shadowing": "unity",
                "scale": "linear", "weighted": false, "starts": 3,
                "limits": {"n": {"fixed": 1.5}}, "filter": {"theta_r_max_deg": 80}}"#,
        )
        .unwrap();
        assert_eq!(cli, page);
        let (specs, cfg) = cli.resolve().unwrap();
        assert_eq!((specs.clone(), cfg), page.resolve().unwrap());
        // ggx+beckmann, mix, paper-exp and the ten pairs, mix (beckmann+paper-exp) once.
        assert_eq!(specs.len(), 12);
        assert_eq!(specs[0].name(), "mix(ggx+beckmann)/standard/nk/unity");
        // Written back with the canonical names only.
        let json = serde_json::to_value(&cli).unwrap();
        assert_eq!(
            json["models"],
            serde_json::json!(["ggx+beckmann", "mix", "paper-exp", "pairs"])
        );
    }

    #[test]
    fn three_lobes_are_asked_for_by_name_or_by_the_triples_keyword() {
        let argv = [
            "specula",
            "fit",
            "data.csv",
            "--lobes",
            "beckmann+ggx+paper-exponential",
            "--bound",
            "m3=0.3:1.5",
        ];
        let Command::Fit(a) = Cli::try_parse_from(argv).unwrap().command else {
            panic!("not fit");
        };
        assert_eq!(a.distribution.to_string(), "beckmann+ggx+paper-exp");
        let (cli, _) = a.opts.request(&[ModelSet::One(a.distribution)]).unwrap();
        let (specs, cfg) = cli.resolve().unwrap();
        assert_eq!(specs[0].family_name(), "mix(beckmann+ggx+paper-exp)");
        assert_eq!(
            (cfg.limits.m3.min, cfg.limits.m3.max),
            (Some(0.3), Some(1.5))
        );
        // `all,pairs` stays 14 models; `triples` adds the 20 three-lobe ones.
        let a = compare_args(&["--distributions", "all,pairs,triples"]);
        let (cli, _) = a.opts.request(&a.distributions).unwrap();
        assert_eq!(cli.resolve().unwrap().0.len(), 34);
    }

    #[test]
    fn the_defaults_are_the_page_s_defaults() {
        let a = compare_args(&["--distributions", "beckmann"]);
        let (cli, _) = a.opts.request(&a.distributions).unwrap();
        assert_eq!(cli, FitRequest::default());
    }

    #[test]
    fn the_analyzer_s_old_spellings_are_aliases() {
        for (given, want) in [
            ("u", PolarizationChoice::Unpolarized),
            ("none", PolarizationChoice::Unpolarized),
            ("unpolarized", PolarizationChoice::Unpolarized),
            ("s", PolarizationChoice::S),
        ] {
            assert_eq!(compare_args(&["--pol", given]).select.read.pol, Some(want));
        }
        let e = Cli::try_parse_from(["specula", "compare", "d.csv", "--pol", "x"]).unwrap_err();
        assert!(
            e.to_string()
                .contains("[possible values: s, p, unpolarized]"),
            "{e}"
        );
    }
}

#[cfg(test)]
mod doc_tests {
    use specula_analysis::{
        Choice, DistributionChoice, FresnelChoice, NormalizationChoice, PolarizationChoice,
        ShadowingChoice,
    };

    /// `a|b|c` of the canonical names, as docs/cli.md writes an option's values.
    fn bar<T: Choice>() -> String {
        let names: Vec<&str> = T::ALL.iter().map(|c| c.name()).collect();
        names.join("|")
    }

    /// docs/cli.md lists the options' values as the enums name them.
    #[test]
    fn the_cli_docs_name_every_choice_as_the_enums_do() {
        let doc = include_str!("../../../docs/cli.md");
        for want in [
            format!(
                "`--distribution {}|mix|A+B|A+B+C`",
                bar::<DistributionChoice>()
            ),
            format!("`--normalization {}`", bar::<NormalizationChoice>()),
            format!("`--fresnel {}`", bar::<FresnelChoice>()),
            format!("`--shadowing {}`", bar::<ShadowingChoice>()),
            format!("`--pol {}`", bar::<PolarizationChoice>()),
        ] {
            assert!(doc.contains(&want), "docs/cli.md lacks {want}");
        }
        assert!(!doc.contains("s|p|u`"), "the old analyzer spelling");
    }
}
