//! `specula fit --material` on an out-of-plane CSV (and the same points as a Zemax table)
//! of a synthetic model whose shared m and per-band index are known, on a MERL file and on
//! an RGL measured BSDF.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;
use specula_brdf::{Distribution, Geometry, Model, ModelParams, Polarization};
use specula_data::rgl::read_rgl;

fn specula(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_specula"))
        .args(args)
        .output()
        .expect("run specula")
}

/// [`specula`], which must succeed (else its stderr is the failure).
fn specula_ok(args: &[&str]) -> Output {
    let out = specula(args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// The data rows of a project CSV, split into fields.
fn csv_rows(text: &str) -> Vec<Vec<&str>> {
    text.lines()
        .filter(|l| !l.starts_with('#'))
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect()
}

const M_TRUE: f64 = 0.25;
/// (λ nm, n, ρd, ρs).
const BANDS: [(f64, f64, f64, f64); 2] = [(1300.0, 1.6, 0.02, 0.7), (1800.0, 2.1, 0.05, 0.9)];

/// The truth's points on a θr × φr hemisphere at three θi, both analyzers, as project CSV.
fn write_csv(path: &Path, pols: &[Polarization]) {
    let mut t = String::from(
        "sample,theta_i_deg,phi_i_deg,theta_r_deg,phi_r_deg,lambda_nm,polarization,brdf_sr\n",
    );
    for &(lambda, n, rd, rs) in &BANDS {
        let model = Model::new(ModelParams::paper(
            Distribution::Beckmann,
            rd,
            rs,
            M_TRUE,
            n,
        ))
        .unwrap();
        for &pol in pols {
            for ti in [15.0f64, 40.0, 65.0] {
                for tr in [10.0f64, 30.0, 50.0, 70.0] {
                    for k in 0..8 {
                        let pr = 45.0 * k as f64;
                        let g = Geometry::new(ti, 0.0, tr, pr).unwrap();
                        let f = model.eval(&g, lambda, pol).unwrap();
                        writeln!(t, "x,{ti},0,{tr},{pr},{lambda},{},{f:e}", pol.name()).unwrap();
                    }
                }
            }
        }
    }
    std::fs::write(path, t).unwrap();
}

fn param(fit: &Value, name: &str) -> f64 {
    fit["report"]["params"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == name)
        .unwrap_or_else(|| panic!("no {name}"))["value"]
        .as_f64()
        .unwrap()
}

#[test]
fn material_fit_of_an_out_of_plane_csv_recovers_the_truth() {
    let dir = std::env::temp_dir().join(format!("specula-material-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("hemi.csv");
    write_csv(&csv, &[Polarization::S, Polarization::P]);
    let out = specula_ok(&[
        "fit",
        csv.to_str().unwrap(),
        "--material",
        "--json",
        "--unweighted",
    ]);
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["schema"], "specula-fit-material");
    let c = &v["materials"][0];
    let fit = &c["material"];
    assert!((param(fit, "m") - M_TRUE).abs() < 1e-6 * M_TRUE);
    for &(lambda, n, rd, _) in &BANDS {
        assert!((param(fit, &format!("n@{lambda}nm")) - n).abs() < 1e-6 * n);
        assert!((param(fit, &format!("rho_d@{lambda}nm")) - rd).abs() < 1e-6 * rd);
    }
    assert_eq!(fit["per_theta_i"].as_array().unwrap().len(), 3);
    // Out of plane only (φr = 0° and 180° are the plane's only points): the curves are the
    // in-plane remnants, and each θi has a comparison row.
    assert_eq!(c["rows"].as_array().unwrap().len(), 3);

    // The text output has the per-θi residual and comparison tables.
    let out = specula_ok(&["fit", csv.to_str().unwrap(), "--material", "--unweighted"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("residuals per θi:"), "{text}");
    assert!(
        text.contains("per-curve m against the material m"),
        "{text}"
    );

    // A bad sharing: exit 2 and one line naming the option and the parameters.
    let out = specula(&[
        "fit",
        csv.to_str().unwrap(),
        "--material",
        "--share",
        "k=band",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--share") && err.contains("rho_d, rho_s, m, n"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// A MERL `.binary` file of a known model (the paper's Beckmann, unpolarized, a real index;
/// one cell in ~150 kept, the others missing) opened by the CLI: `read` counts the kept
/// cells of the chosen channel, and `fit --material` of it recovers the model's m and n.
#[test]
fn a_merl_file_is_read_and_fitted_as_a_material() {
    use specula_data::merl::{CELLS, MerlGrid, cell_index, write_merl};
    let (m, n, rd, rs) = (0.25, 1.6, 0.02, 0.7);
    let model = Model::new(ModelParams::paper(Distribution::Beckmann, rd, rs, m, n)).unwrap();
    let full = MerlGrid::from_fn(|_, [ti, pi, tr, pr]| {
        let g = Geometry::new(ti, pi, tr, pr).ok()?;
        model.eval(&g, 700.0, Polarization::Unpolarized).ok()
    });
    // Keep every 6th θh, 10th θd and 20th φd cell (15 × 9 × 9 = 1215 per channel, less
    // those below the horizon); the green channel is left empty.
    let mut raw = vec![-1.0; 3 * CELLS];
    let mut kept = 0;
    for ih in (0..90).step_by(6) {
        for id in (0..90).step_by(10) {
            for ip in (0..180).step_by(20) {
                for ch in [0, 2] {
                    let c = ch * CELLS + cell_index(ih, id, ip);
                    raw[c] = full.raw()[c];
                    if ch == 0 && raw[c] >= 0.0 {
                        kept += 1;
                    }
                }
            }
        }
    }
    assert!(kept > 800, "{kept}");
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("beckmann-0.25.binary");
    let mut bytes = Vec::new();
    write_merl(&MerlGrid::from_raw(raw).unwrap(), &mut bytes).unwrap();
    std::fs::write(&path, bytes).unwrap();
    let file = path.to_str().unwrap();

    // As CSV rows: the kept red cells, each the model at its angles, named after the file.
    let csv_out = dir.path().join("red.csv");
    specula_ok(&[
        "convert",
        file,
        csv_out.to_str().unwrap(),
        "--merl-channel",
        "red",
    ]);
    let text = std::fs::read_to_string(&csv_out).unwrap();
    let rows = csv_rows(&text);
    assert_eq!(rows.len(), kept);
    for r in &rows {
        assert_eq!(
            (r[0], r[5], r[6]),
            ("beckmann-0.25", "700", "unpolarized"),
            "{r:?}"
        );
        let a: Vec<f64> = r[1..5].iter().map(|x| x.parse().unwrap()).collect();
        let want = model
            .eval(
                &Geometry::new(a[0], a[1], a[2], a[3]).unwrap(),
                700.0,
                Polarization::Unpolarized,
            )
            .unwrap();
        let got: f64 = r[7].parse().unwrap();
        assert!((got - want).abs() <= 1e-9 * want, "{r:?}: {want}");
    }
    // Green has no valid cell: an error that says so, nothing written.
    let green = dir.path().join("green.csv");
    let out = specula(&[
        "convert",
        file,
        green.to_str().unwrap(),
        "--merl-channel",
        "green",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("no valid cell") && err.contains("green"),
        "{err}"
    );
    assert!(!green.exists());

    let out = specula_ok(&[
        "fit",
        file,
        "--merl-channel",
        "red",
        "--material",
        "--no-curves",
        "--unweighted",
        "--json",
    ]);
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let fit = &v["materials"][0]["material"];
    assert!((param(fit, "m") - m).abs() < 1e-6 * m, "{fit}");
    assert!((param(fit, "n@700nm") - n).abs() < 1e-6 * n, "{fit}");
    assert!((param(fit, "rho_d@700nm") - rd).abs() < 1e-6 * rd, "{fit}");
    assert_eq!(fit["n_used"].as_u64(), Some(kept as u64));
    // That fit took its points straight from the grid; a sample selection takes them from
    // the dataset rows instead: the same points, the same minimum.
    let out = specula_ok(&[
        "fit",
        file,
        "--merl-channel",
        "red",
        "--sample",
        "beckmann-0.25",
        "--material",
        "--no-curves",
        "--unweighted",
        "--json",
    ]);
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let rows_fit = &v["materials"][0]["material"];
    assert_eq!(rows_fit["n_used"], fit["n_used"]);
    let (a, b) = (
        fit["report"]["sse"].as_f64().unwrap(),
        rows_fit["report"]["sse"].as_f64().unwrap(),
    );
    assert!(
        (a - b).abs() <= 1e-9 * a.max(1e-300) + 1e-30,
        "SSE {a} vs {b}"
    );
    // --wavelength picks the channel by its label; another λ is named.
    let out = specula(&[
        "fit",
        file,
        "--material",
        "--no-curves",
        "--wavelength",
        "1550",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("no MERL channel at --wavelength 1550"),
        "{err}"
    );

    // --merl-channel on another file is an error that names the option.
    let csv = dir.path().join("x.csv");
    write_csv(&csv, &[Polarization::S]);
    let out = specula(&[
        "convert",
        csv.to_str().unwrap(),
        "y.csv",
        "--merl-channel",
        "red",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--merl-channel"));
}

/// The RGL fixture of specula-data (`crates/data/tests/fixtures/rgl/iso.bsdf`, checked there
/// against Mitsuba 3.9.1): `convert` lists its points on the hemisphere grid, `fit
/// --material` takes them, and bad options say what is wrong.
fn rgl_fixture() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../data/tests/fixtures/rgl/iso.bsdf")
}

#[test]
fn convert_lists_the_hemisphere_points_of_an_rgl_file() {
    let dir = tempfile::tempdir().unwrap();
    let out_csv = dir.path().join("iso.csv");
    let file = rgl_fixture();
    specula_ok(&[
        "convert",
        file.to_str().unwrap(),
        out_csv.to_str().unwrap(),
        "--rgl-wavelength",
        "1550,2100",
    ]);
    let bsdf = read_rgl(&std::fs::read(&file).unwrap(), "iso.bsdf").unwrap();
    let text = std::fs::read_to_string(&out_csv).unwrap();
    let rows = csv_rows(&text);
    // 4 θi nodes × 30 θr × 60 φr × 2 λ, every one above the horizon.
    assert_eq!(rows.len(), 4 * 1800 * 2);
    for r in rows.iter().step_by(131) {
        assert_eq!((r[0], r[6]), ("iso", "unpolarized"), "{r:?}");
        let a: Vec<f64> = r[1..6].iter().map(|x| x.parse().unwrap()).collect();
        assert_eq!(a[1], 0.0);
        assert!(a[4] == 1550.0 || a[4] == 2100.0);
        let want = bsdf.eval_deg(a[0], a[1], a[2], a[3], a[4]).unwrap();
        let got: f64 = r[7].parse().unwrap();
        assert!((got - want).abs() <= 1e-12 * want, "{r:?}: {want}");
    }
}

#[test]
fn fit_material_takes_an_rgl_file() {
    let file = rgl_fixture();
    let out = specula_ok(&[
        "fit",
        file.to_str().unwrap(),
        "--material",
        "--json",
        "--unweighted",
        "--no-curves",
        "--rgl-wavelength",
        "1800",
    ]);
    // The synthetic file is no microfacet model (random tables): the fit is only asked to
    // take every point — 4 θi nodes × 1800 directions at one λ — in one band.
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let m = &v["materials"][0]["material"];
    assert_eq!(m["n_used"], 7200, "{m:.300}");
    assert_eq!(m["bands"][0]["lambda_nm"], 1800.0);
    let per_ti: Vec<f64> = m["per_theta_i"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["at"].as_f64().unwrap())
        .collect();
    let want: Vec<f64> = read_rgl(&std::fs::read(&file).unwrap(), "iso.bsdf")
        .unwrap()
        .theta_i_deg();
    assert_eq!(per_ti, want);
}

/// `specula convert IN OUT EXTRA…`: exits 2 and writes nothing; its stderr.
fn convert_fails(input: &Path, extra: &[&str]) -> String {
    let dir = tempfile::tempdir().unwrap();
    let o = dir.path().join("x.csv");
    let mut args = vec!["convert", input.to_str().unwrap(), o.to_str().unwrap()];
    args.extend_from_slice(extra);
    let out = specula(&args);
    assert_eq!(out.status.code(), Some(2));
    assert!(!o.exists());
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn bad_rgl_options_are_input_errors() {
    let file = rgl_fixture();
    let err = convert_fails(&file, &["--rgl-wavelength", "900"]);
    assert!(
        err.contains("outside") && err.contains("1200 to 2400") && err.contains("--rgl-wavelength"),
        "{err}"
    );
    // --rgl-wavelength on a file that is not an RGL tensor file.
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("a.csv");
    std::fs::write(
        &csv,
        "sample,theta_i_deg,phi_i_deg,theta_r_deg,phi_r_deg,lambda_nm,polarization,brdf_sr\n\
         x,10,0,10,180,1500,s,0.5\n",
    )
    .unwrap();
    let err = convert_fails(&csv, &["--rgl-wavelength", "1500"]);
    assert!(err.contains("not an RGL"), "{err}");
    // A truncated tensor file: the reader's error, located.
    let cut = dir.path().join("cut.bsdf");
    let bytes = std::fs::read(&file).unwrap();
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let err = convert_fails(&cut, &[]);
    assert!(
        err.contains("cut.bsdf") && err.contains("truncated"),
        "{err}"
    );
}
