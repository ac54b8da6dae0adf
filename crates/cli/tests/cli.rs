//! The `specula` binary, run on small files in a temporary directory.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;
use specula_analysis::{FitConfig, ModelSpec, curves, default_bounds, fit_curve};
use specula_brdf::{Distribution, Model, ModelParams, Polarization};
use specula_data::Selection;

fn specula(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_specula"))
        .args(args)
        .output()
        .expect("run specula")
}

fn ok(out: &Output) -> String {
    assert!(
        out.status.success(),
        "exit {:?}\nstderr: {}",
        out.status.code(),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout.clone()).expect("utf-8 stdout")
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// A reduced demo dataset: 2 wavelengths × 2 θi, all four samples.
fn small_demo(dir: &Path) -> PathBuf {
    let path = dir.join("demo.csv");
    let out = specula(&[
        "demo",
        "--out",
        s(&path),
        "--wavelengths",
        "1500,1550",
        "--theta-i",
        "10,30",
    ]);
    ok(&out);
    assert!(path.exists());
    path
}

/// `--lambda` on a file that has its own wavelengths selects nothing: every wavelength is
/// fitted, and stderr says so and names `--wavelength`, which selects.
#[test]
fn lambda_on_a_file_with_its_own_wavelengths_says_it_selects_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let data = small_demo(dir.path());
    let args = [
        "fit",
        s(&data),
        "--sample",
        "2#",
        "--pol",
        "s",
        "--theta-i",
        "30",
    ];
    let out = specula(&[&args[..], &["--lambda", "1550", "--json"]].concat());
    let v: Value = serde_json::from_str(&ok(&out)).unwrap();
    let lambdas: Vec<f64> = v["fits"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["id"]["lambda_nm"].as_f64().unwrap())
        .collect();
    assert_eq!(lambdas, [1500.0, 1550.0]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("the file gives its own wavelengths (2 wavelengths, 1500–1550 nm)")
            && err.contains("--lambda 1550 only labels rows without one and selects nothing")
            && err.contains("--wavelength NM"),
        "{err}"
    );
    // --wavelength selects, without the note.
    let out = specula(&[&args[..], &["--wavelength", "1550", "--json"]].concat());
    let v: Value = serde_json::from_str(&ok(&out)).unwrap();
    assert_eq!(v["fits"].as_array().unwrap().len(), 1);
    assert!(!String::from_utf8_lossy(&out.stderr).contains("selects nothing"));
}

#[test]
fn demo_fit_json_matches_the_analysis_crate() {
    let dir = tempfile::tempdir().unwrap();
    let data = small_demo(dir.path());
    let out = specula(&[
        "fit",
        s(&data),
        "--sample",
        "2#",
        "--pol",
        "s",
        "--wavelength",
        "1550",
        "--theta-i",
        "30",
        "--distribution",
        "paper-exp",
        "--json",
    ]);
    let v: Value = serde_json::from_str(&ok(&out)).unwrap();
    assert_eq!(v["schema"], "specula-fit");
    let fits = v["fits"].as_array().unwrap();
    assert_eq!(fits.len(), 1);
    let fit = &fits[0];
    assert_eq!(fit["id"]["sample"], "2#");
    assert_eq!(fit["id"]["polarization"], "s");
    // The same fit through the library.
    let ds = specula_data::read_path(&data, None).unwrap().dataset;
    let sel = Selection {
        sample: ds.sample_by_id("2#"),
        polarization: Some(Polarization::S),
        lambda_nm: Some(1550.0),
        theta_i_deg: Some(30.0),
    };
    let cs = curves(&ds, &sel);
    let lib = fit_curve(
        &cs[0],
        &ModelSpec::paper(Distribution::PaperExponential),
        &FitConfig::default(),
    )
    .unwrap();
    let sse = fit["report"]["sse"].as_f64().unwrap();
    assert!(
        ((sse - lib.sse()) / lib.sse()).abs() <= 1e-12,
        "{sse} vs {}",
        lib.sse()
    );
    // Every parameter within its bounds.
    for p in fit["report"]["params"].as_array().unwrap() {
        let name = p["name"].as_str().unwrap();
        let value = p["value"].as_f64().unwrap();
        let (lo, hi) = default_bounds(name).unwrap();
        assert!(
            value >= lo && value <= hi,
            "{name} = {value} outside [{lo}, {hi}]"
        );
    }
    assert_eq!(fit["excluded"]["undefined_geometry"], 1);
    // ρs·F(0°) with its standard error, as the library derives it, and F(0°) of the fitted
    // n by hand ((n − 1)/(n + 1))².
    let d = &fit["derived"][0];
    assert_eq!(d["name"], "rho_s_f0");
    let n = param(fit, "n")["value"].as_f64().unwrap();
    let rho_s = param(fit, "rho_s")["value"].as_f64().unwrap();
    let f0 = ((n - 1.0) / (n + 1.0)).powi(2);
    assert!(
        (d["value"].as_f64().unwrap() / (rho_s * f0) - 1.0).abs() < 1e-12,
        "{d}"
    );
    assert_eq!(d["value"], serde_json::json!(lib.derived[0].value));

    // Text output of several curves, with a summary line.
    let text = ok(&specula(&[
        "fit",
        s(&data),
        "--theta-i",
        "30",
        "--wavelength",
        "1500",
    ]));
    assert!(text.contains("[[Fit Statistics]]") && text.contains("rho_d:"));
    assert!(text.contains("of 8 fits converged"), "{text}");
    assert!(text.contains("derived: ρs·F(0°) = "), "{text}");

    // A joint s + p fit with a complex index.
    let v: Value = serde_json::from_str(&ok(&specula(&[
        "fit",
        s(&data),
        "--sample",
        "3#",
        "--wavelength",
        "1550",
        "--theta-i",
        "30",
        "--joint",
        "--fresnel",
        "nk",
        "--normalization",
        "standard",
        "--json",
    ])))
    .unwrap();
    assert_eq!(v["schema"], "specula-fit-joint");
    assert_eq!(v["fits"][0]["ids"].as_array().unwrap().len(), 2);
}

#[test]
fn compare_prints_the_table_and_json() {
    let dir = tempfile::tempdir().unwrap();
    let data = small_demo(dir.path());
    let text = ok(&specula(&["compare", s(&data), "--theta-i", "30"]));
    println!("{text}");
    for needle in [
        "beckmann",
        "paper-exp",
        "best (SSE)",
        "1#",
        "2#",
        "3#",
        "4#",
        "best by ΣAIC",
    ] {
        assert!(text.contains(needle), "missing {needle:?} in\n{text}");
    }
    // One best mark per sample × polarization row.
    let rows: Vec<&str> = text
        .lines()
        .filter(|l| {
            l.starts_with(|c: char| c.is_ascii_digit()) && (l.contains(" s ") || l.contains(" p "))
        })
        .collect();
    assert_eq!(rows.len(), 8, "{text}");
    for r in rows {
        assert_eq!(r.matches('*').count(), 1, "{r}");
    }
    let v: Value = serde_json::from_str(&ok(&specula(&[
        "compare",
        s(&data),
        "--theta-i",
        "30",
        "--distributions",
        "beckmann,ggx,mix",
        "--json",
    ])))
    .unwrap();
    assert_eq!(v["schema"], "specula-compare");
    let cmp = &v["comparison"];
    assert_eq!(cmp["models"].as_array().unwrap().len(), 3);
    assert_eq!(cmp["samples"].as_array().unwrap().len(), 4);
    for smp in cmp["samples"].as_array().unwrap() {
        assert!(smp["best_sse"].is_string(), "{smp}");
        assert!(smp["best_aic"].is_string());
    }
    assert_eq!(cmp["curves"].as_array().unwrap().len(), 16);
}

fn png_size(bytes: &[u8]) -> (u32, u32) {
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
    assert_eq!(&bytes[12..16], b"IHDR");
    let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
    (be(&bytes[16..20]), be(&bytes[20..24]))
}

#[test]
fn plot_writes_png_and_svg() {
    let dir = tempfile::tempdir().unwrap();
    let data = small_demo(dir.path());
    for fig in ["1", "2", "3", "4", "5"] {
        let png = dir.path().join(format!("fig{fig}.png"));
        ok(&specula(&[
            "plot",
            s(&data),
            "--figure",
            fig,
            "--out",
            s(&png),
        ]));
        let bytes = std::fs::read(&png).unwrap();
        let (w, h) = png_size(&bytes);
        assert!(w >= 1000 && h >= 600, "fig {fig}: {w}×{h}");
        assert!(
            bytes.len() > 20_000,
            "fig {fig}: only {} bytes",
            bytes.len()
        );
    }
    for fig in ["1", "2", "5"] {
        let svg = dir.path().join(format!("fig{fig}.svg"));
        ok(&specula(&[
            "plot",
            s(&data),
            "--figure",
            fig,
            "--sample",
            "4#",
            "--out",
            s(&svg),
        ]));
        let text = std::fs::read_to_string(&svg).unwrap();
        let start = text.trim_start();
        assert!(
            start.starts_with("<svg") || start.starts_with("<?xml"),
            "{}",
            &text[..80]
        );
        assert!(text.contains("<text"), "fig {fig}: no text");
        assert!(text.contains("θr"), "fig {fig}: no θr axis label");
        assert!(text.trim_end().ends_with("</svg>"));
    }
    // A bad figure number or extension is bad input.
    let out = specula(&["plot", s(&data), "--figure", "7", "--out", "x.png"]);
    assert_eq!(out.status.code(), Some(2));
    let out = specula(&[
        "plot",
        s(&data),
        "--figure",
        "1",
        "--out",
        s(&dir.path().join("x.gif")),
    ]);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn convert_round_trips() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("one.csv");
    ok(&specula(&[
        "demo",
        "--out",
        s(&csv),
        "--wavelengths",
        "1550",
        "--theta-i",
        "30",
        "--samples",
        "1#,4#",
    ]));
    let json = dir.path().join("one.json");
    let back = dir.path().join("back.csv");
    let txt = dir.path().join("one.txt");
    ok(&specula(&["convert", s(&csv), s(&json)]));
    ok(&specula(&["convert", s(&json), s(&back)]));
    ok(&specula(&["convert", s(&back), s(&txt)]));
    // The binary format, written and read by convert (detected by its magic,
    // whatever the name).
    let sdb = dir.path().join("one.sdb");
    let renamed = dir.path().join("one.data");
    let from_sdb = dir.path().join("from-sdb.csv");
    ok(&specula(&["convert", s(&csv), s(&sdb)]));
    std::fs::copy(&sdb, &renamed).unwrap();
    ok(&specula(&["convert", s(&renamed), s(&from_sdb)]));
    let a = specula_data::read_path(&csv, None).unwrap().dataset;
    let d = specula_data::read_path(&from_sdb, None).unwrap().dataset;
    assert!(a == d, "CSV → binary → CSV changed the dataset");
    let b = specula_data::read_path(&back, None).unwrap().dataset;
    let c = specula_data::read_path(&json, None).unwrap().dataset;
    assert_eq!(
        a.len(),
        2 * 2 * a.curve(0, Polarization::S, 1550.0, 30.0).unwrap().len()
    );
    assert!(a == b, "CSV → JSON → CSV changed the dataset");
    assert!(a == c, "CSV → JSON changed the dataset");
    assert!(txt.exists());
}

#[test]
fn eval_matches_specula_brdf() {
    let dir = tempfile::tempdir().unwrap();
    let data = small_demo(dir.path());
    let fit_json = dir.path().join("fit.json");
    let out = ok(&specula(&[
        "fit",
        s(&data),
        "--sample",
        "1#",
        "--pol",
        "p",
        "--wavelength",
        "1500",
        "--theta-i",
        "30",
        "--json",
    ]));
    std::fs::write(&fit_json, &out).unwrap();
    let v: Value = serde_json::from_str(&out).unwrap();
    let params: ModelParams = serde_json::from_value(v["fits"][0]["params"].clone()).unwrap();
    let model = Model::new(params).unwrap();
    let e: Value = serde_json::from_str(&ok(&specula(&[
        "eval",
        "--model",
        s(&fit_json),
        "--theta-i",
        "30",
        "--theta-r",
        "-20,0,10,29.5,30,60",
        "--wavelength",
        "1500",
        "--pol",
        "p",
        "--json",
    ])))
    .unwrap();
    let pts = e["points"].as_array().unwrap();
    assert_eq!(pts.len(), 6);
    for p in pts {
        let tr = p["theta_r_deg"].as_f64().unwrap();
        let want = model
            .eval_in_plane(30.0, tr, 1500.0, Polarization::P)
            .unwrap();
        let got = p["brdf_sr"].as_f64().unwrap();
        assert!(
            ((got - want) / want).abs() <= 1e-15,
            "θr {tr}: {got} vs {want}"
        );
    }
    // Bare model parameters work too; the text output is a table.
    let bare = dir.path().join("model.json");
    std::fs::write(&bare, serde_json::to_string(&params).unwrap()).unwrap();
    let text = ok(&specula(&[
        "eval",
        "--model",
        s(&bare),
        "--theta-i",
        "30",
        "--theta-r",
        "30",
        "--wavelength",
        "1500",
        "--pol",
        "p",
    ]));
    let line = text.lines().nth(1).unwrap();
    let got: f64 = line.split('\t').nth(1).unwrap().parse().unwrap();
    let want = model
        .eval_in_plane(30.0, 30.0, 1500.0, Polarization::P)
        .unwrap();
    assert_eq!(got, want);
    // The retro-reflection point is undefined under the paper's normalization: bad input.
    let out = specula(&[
        "eval",
        "--model",
        s(&bare),
        "--theta-i",
        "30",
        "--theta-r",
        "-30",
        "--wavelength",
        "1500",
    ]);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn bad_input_exits_2_with_the_place() {
    let dir = tempfile::tempdir().unwrap();
    let data = small_demo(dir.path());
    // Corrupt the BRDF of the third data row.
    let text = std::fs::read_to_string(&data).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let first_data = lines
        .iter()
        .position(|l| !l.starts_with('#') && l.chars().next().is_some_and(|c| c.is_ascii_digit()))
        .unwrap();
    let bad_line = first_data + 2;
    let mut fields: Vec<String> = lines[bad_line].split(',').map(String::from).collect();
    fields[2] = "abc".into();
    lines[bad_line] = fields.join(",");
    let bad = dir.path().join("bad.csv");
    std::fs::write(&bad, lines.join("\n")).unwrap();
    for cmd in ["fit", "compare", "convert"] {
        let mut args = vec![cmd, s(&bad)];
        let out_path = dir.path().join("out.json");
        if cmd == "convert" {
            args.push(s(&out_path));
        }
        let out = specula(&args);
        assert_eq!(out.status.code(), Some(2), "{cmd}");
        let err = String::from_utf8_lossy(&out.stderr);
        let first = err.lines().next().unwrap_or("");
        assert!(
            first.starts_with(&format!("{}:{}:", s(&bad), bad_line + 1)),
            "{cmd}: {err}"
        );
        assert_eq!(err.lines().count(), 1, "{cmd}: one line expected: {err}");
    }
    // A missing file, an unknown sample, a bad model file.
    let out = specula(&["fit", s(&dir.path().join("missing.csv"))]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("missing.csv"));
    let out = specula(&["fit", s(&data), "--sample", "9#"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no sample \"9#\""));
    let model = dir.path().join("m.json");
    std::fs::write(&model, "{\n  \"rho_d\": 0.1,\n  oops\n}").unwrap();
    let out = specula(&[
        "eval",
        "--model",
        s(&model),
        "--theta-i",
        "30",
        "--theta-r",
        "30",
        "--wavelength",
        "1550",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.starts_with(&format!("{}:3:", s(&model))), "{err}");
    let out = specula(&["fit", s(&data), "--distribution", "lorentz"]);
    assert_eq!(out.status.code(), Some(2));
    // A selection that matches nothing.
    let out = specula(&["fit", s(&data), "--wavelength", "999"]);
    assert_eq!(out.status.code(), Some(2));
}

// ---- Real files as they come (issue #14, item 5) ----------------------------------------

/// The model the raw files are generated with (the paper's Beckmann model).
fn truth() -> Model {
    Model::beckmann(0.02, 0.8, 0.15, 1.6).unwrap()
}

/// θr of the raw files: −89° … 89° in 1° steps (179 points).
fn raw_theta_r() -> Vec<f64> {
    (-89..=89).map(f64::from).collect()
}

/// Points planted at grazing angles (|θr| ≥ 88°: ten times too bright, an edge artefact).
const GRAZING: [f64; 4] = [-89.0, -88.0, 88.0, 89.0];
/// Points planted at the instrument floor 1e-4 written into the file.
const FLOOR: [f64; 5] = [-70.0, -60.0, -50.0, -30.0, -20.0];

/// A measured in-plane file as an instrument writes it: a comment header, then θr and BRDF
/// in two whitespace-separated columns; no σ, no λ; θi = 41.4° by a `# theta_i` line (or not
/// at all). `extra` adds two more numeric columns (detector and reference volts).
fn raw_file(dir: &Path, name: &str, theta_i_line: bool, extra: bool) -> PathBuf {
    let model = truth();
    let mut text = String::from("# goniometer export 2026-11-30, sample A, in-plane\n");
    text.push_str("# detector InGaAs, source 1550 nm laser, no analyzer\n");
    if theta_i_line {
        text.push_str("# theta_i = 41.4\n");
    }
    for tr in raw_theta_r() {
        let mut f = model
            .eval_in_plane(41.4, tr, 1550.0, Polarization::Unpolarized)
            .unwrap();
        assert!(
            f > 2e-4,
            "the true values must stay above the test's --min-brdf"
        );
        if GRAZING.contains(&tr) {
            f *= 10.0;
        }
        if FLOOR.contains(&tr) {
            f = 1e-4;
        }
        if extra {
            text.push_str(&format!("{tr}\t{f}\t0.731\t1.002\n"));
        } else {
            text.push_str(&format!("{tr}  {f}\n"));
        }
    }
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

fn fail(out: &Output) -> String {
    assert_eq!(
        out.status.code(),
        Some(2),
        "expected bad input; stdout: {}",
        String::from_utf8_lossy(&out.stdout)
    );
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(err.lines().count(), 1, "one line expected: {err}");
    err
}

fn param<'a>(fit: &'a Value, name: &str) -> &'a Value {
    fit["report"]["params"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == name)
        .unwrap_or_else(|| panic!("no parameter {name} in {fit}"))
}

#[test]
fn a_raw_column_file_without_lambda_fits_with_filters() {
    let dir = tempfile::tempdir().unwrap();
    let raw = raw_file(dir.path(), "scan.txt", true, false);
    let args = [
        "fit",
        s(&raw),
        "--theta-r-max",
        "88",
        "--min-brdf",
        "2e-4",
        "--json",
    ];
    let out = specula(&args);
    let v: Value = serde_json::from_str(&ok(&out)).unwrap();
    // No λ in the file: a real-n fit runs with the placeholder λ and says so.
    assert_eq!(v["assumed_lambda_nm"], 1550.0);
    assert!(String::from_utf8_lossy(&out.stderr).contains("no wavelength in the file"));
    let fit = &v["fits"][0];
    assert_eq!(fit["id"]["lambda_nm"], 1550.0);
    assert_eq!(fit["id"]["theta_i_deg"], 41.4);
    // The filters dropped exactly the planted points, and say so.
    let f = &v["filters"];
    assert_eq!(f["theta_r_max_deg"], 88.0);
    assert_eq!(f["min_brdf_sr"], 2e-4);
    assert_eq!(f["dropped"]["theta_r_max"], GRAZING.len());
    assert_eq!(f["dropped"]["min_brdf"], FLOOR.len());
    assert_eq!(f["curves"][0]["kept"], 179 - 4 - 5);
    assert_eq!(fit["n_used"], 179 - 4 - 5);
    // What is left is the model: the fit finds it.
    for (name, want) in [("rho_d", 0.02), ("rho_s", 0.8), ("m", 0.15), ("n", 1.6)] {
        let got = param(fit, name)["value"].as_f64().unwrap();
        assert!((got - want).abs() <= 1e-6 * want, "{name}: {got} vs {want}");
    }
    // Without the filters the planted points pull the fit off.
    let v: Value = serde_json::from_str(&ok(&specula(&["fit", s(&raw), "--json"]))).unwrap();
    let m = param(&v["fits"][0], "m")["value"].as_f64().unwrap();
    assert!(
        (m - 0.15).abs() > 1e-3,
        "m = {m} despite the planted points"
    );
    assert_eq!(v["filters"]["dropped"]["theta_r_max"], 0);
    assert!(v["filters"]["theta_r_max_deg"].is_null());
    // The text output counts the dropped points per curve and in total.
    let text = ok(&specula(&args[..6]));
    assert!(
        text.contains("filtered: 4 at |θr| ≥ 88°, 5 with BRDF < 0.0002"),
        "{text}"
    );
    assert!(
        text.contains("filters dropped 4 at |θr| ≥ 88°, 5 with BRDF < 0.0002 (179 points in 1 curve, 170 kept)"),
        "{text}"
    );
    // `--min-brdf` at the floor itself keeps the floor points (BRDF < V is dropped) and
    // says so.
    let out = specula(&["fit", s(&raw), "--min-brdf", "1e-4", "--json"]);
    let v: Value = serde_json::from_str(&ok(&out)).unwrap();
    assert_eq!(v["filters"]["dropped"]["min_brdf"], 0);
    assert!(String::from_utf8_lossy(&out.stderr).contains("5 points are exactly at --min-brdf"));
    // --lambda labels the curve; no placeholder then.
    let v: Value = serde_json::from_str(&ok(&specula(&[
        "fit",
        s(&raw),
        "--lambda",
        "633",
        "--json",
    ])))
    .unwrap();
    assert!(v["assumed_lambda_nm"].is_null());
    assert_eq!(v["fits"][0]["id"]["lambda_nm"], 633.0);
    // … and says nothing about it.
    let out = specula(&["fit", s(&raw), "--lambda", "633"]);
    ok(&out);
    assert!(!String::from_utf8_lossy(&out.stderr).contains("selects nothing"));
    // Aluminium from the Rakić table needs λ: bad input naming --lambda.
    let err = fail(&specula(&["fit", s(&raw), "--fresnel", "al-rakic"]));
    assert!(
        err.contains("no wavelength") && err.contains("--lambda"),
        "{err}"
    );
    // compare filters the same way and reports it.
    let v: Value = serde_json::from_str(&ok(&specula(&[
        "compare",
        s(&raw),
        "--theta-r-max",
        "88",
        "--min-brdf",
        "2e-4",
        "--json",
    ])))
    .unwrap();
    assert_eq!(v["filters"]["dropped"]["theta_r_max"], 4);
    assert_eq!(v["filters"]["dropped"]["min_brdf"], 5);
    assert_eq!(v["comparison"]["curves"][0]["outcomes"][0]["n_used"], 170);
}

#[test]
fn columns_and_theta_i_come_from_the_command_line() {
    let dir = tempfile::tempdir().unwrap();
    // Four columns: the reader cannot tell them apart and points to --columns.
    let four = raw_file(dir.path(), "four.txt", true, true);
    let err = fail(&specula(&["fit", s(&four)]));
    assert!(err.contains("cannot tell which of the 4 columns"), "{err}");
    assert!(err.contains("--columns theta_r=1,brdf=2"), "{err}");
    let v: Value = serde_json::from_str(&ok(&specula(&[
        "fit",
        s(&four),
        "--columns",
        "theta_r=1,brdf=2",
        "--theta-r-max",
        "88",
        "--min-brdf",
        "2e-4",
        "--lobes",
        "beckmann",
        "--json",
    ])))
    .unwrap();
    assert_eq!(v["model"], "beckmann");
    let m = param(&v["fits"][0], "m")["value"].as_f64().unwrap();
    assert!((m - 0.15).abs() <= 1e-6, "m = {m}");
    // A malformed mapping, and one that does not fit the file: bad input, one line each.
    let err = fail(&specula(&["fit", s(&four), "--columns", "theta_r"]));
    assert!(
        err.contains("--columns") && err.contains("theta_r"),
        "{err}"
    );
    let err = fail(&specula(&[
        "fit",
        s(&four),
        "--columns",
        "theta_r=1,brdf=7",
    ]));
    assert!(
        err.contains("column 7") && err.contains("4 columns"),
        "{err}"
    );
    // No θi anywhere in the file: --theta-i gives it (and selects it).
    let bare = raw_file(dir.path(), "bare.txt", false, false);
    let err = fail(&specula(&["fit", s(&bare)]));
    assert!(err.contains("no θi") && err.contains("--theta-i"), "{err}");
    let v: Value = serde_json::from_str(&ok(&specula(&[
        "fit",
        s(&bare),
        "--theta-i",
        "41.4",
        "--wavelength",
        "1550",
        "--pol",
        "s",
        "--sample",
        "A",
        "--json",
    ])))
    .unwrap();
    let id = &v["fits"][0]["id"];
    assert_eq!(id["theta_i_deg"], 41.4);
    assert_eq!(id["lambda_nm"], 1550.0);
    assert_eq!(id["polarization"], "s");
    assert_eq!(id["sample"], "A");
    assert!(v["assumed_lambda_nm"].is_null());
    // convert labels the rows the same way; --angle-unit reads radians.
    let csv = dir.path().join("bare.csv");
    ok(&specula(&[
        "convert",
        s(&bare),
        s(&csv),
        "--theta-i",
        "41.4",
        "--lambda",
        "1550",
        "--sample",
        "A",
    ]));
    let ds = specula_data::read_path(&csv, None).unwrap().dataset;
    assert_eq!(ds.len(), 179);
    assert_eq!(ds.wavelengths_nm(), vec![1550.0]);
    assert_eq!(ds.theta_i_values_deg(), vec![41.4]);
    assert_eq!(ds.samples()[0].id, "A");
    let rad = dir.path().join("rad.txt");
    std::fs::write(&rad, "0.5\t0.1\n0.6\t0.2\n").unwrap();
    let csv = dir.path().join("rad.csv");
    ok(&specula(&[
        "convert",
        s(&rad),
        s(&csv),
        "--angle-unit",
        "rad",
        "--theta-i",
        "30",
        "--lambda",
        "633",
    ]));
    let ds = specula_data::read_path(&csv, None).unwrap().dataset;
    assert_eq!(
        ds.theta_r_deg(),
        &[0.5f64.to_degrees(), 0.6f64.to_degrees()]
    );
    assert_eq!(ds.theta_i_deg(), &[30.0, 30.0]);
}

#[test]
fn bounds_and_fixed_parameters_reach_the_fit() {
    let dir = tempfile::tempdir().unwrap();
    let raw = raw_file(dir.path(), "scan.txt", true, false);
    let filt = ["--theta-r-max", "88", "--min-brdf", "2e-4"];
    let run = |extra: &[&str]| -> Value {
        let mut args = vec!["fit", s(&raw), "--json"];
        args.extend_from_slice(&filt);
        args.extend_from_slice(extra);
        serde_json::from_str(&ok(&specula(&args))).unwrap()
    };
    // n held at 1.5 (the truth is 1.6): reported as 1.5, fixed, not counted free.
    let v = run(&["--fix", "n=1.5"]);
    let fit = &v["fits"][0];
    let n = param(fit, "n");
    assert_eq!(n["value"], 1.5);
    assert_eq!(n["fixed"], true);
    assert!(n["stderr"].is_null());
    assert_eq!(fit["params"]["index"]["Real"], 1.5);
    let free: Vec<&str> = fit["report"]["params"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|p| p["fixed"] == false)
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    assert_eq!(free, ["rho_d", "rho_s", "m"]);
    assert_eq!(fit["report"]["n_free"], 3);
    // m bounded above by 0.1 (the truth is 0.15): the fit stays inside.
    let v = run(&["--bound", "m=:0.1", "--bound", "n=1.2:"]);
    let fit = &v["fits"][0];
    let m = param(fit, "m");
    assert!(m["value"].as_f64().unwrap() <= 0.1, "{m}");
    assert_eq!(m["max"], 0.1);
    assert!(fit["params"]["lobe"]["m"].as_f64().unwrap() <= 0.1);
    assert_eq!(param(fit, "n")["min"], 1.2);
    assert!(param(fit, "n")["value"].as_f64().unwrap() >= 1.2);
    // Bad limits: bad input with one line saying what.
    let err = fail(&specula(&["fit", s(&raw), "--fix", "q=1"]));
    assert!(
        err.contains("\"q\"")
            && err.contains("rho_d, rho_s, m, rho_s2, m2, rho_s3, m3, n, k, rms_height_nm"),
        "{err}"
    );
    let err = fail(&specula(&["fit", s(&raw), "--fix", "k=3"]));
    assert!(err.contains("beckmann has no parameter k"), "{err}");
    let err = fail(&specula(&["fit", s(&raw), "--bound", "m=abc:0.3"]));
    assert!(err.contains("\"abc\""), "{err}");
    let err = fail(&specula(&["fit", s(&raw), "--bound", "m0.3"]));
    assert!(err.contains("\"m0.3\""), "{err}");
    let err = fail(&specula(&["fit", s(&raw), "--bound", "m=0.3:0.1"]));
    assert!(err.contains("empty"), "{err}");
    let err = fail(&specula(&["fit", s(&raw), "--fix", "n=0.5"]));
    assert!(err.contains("outside"), "{err}");
    // With n + ik, k exists; in a comparison a name one of the models has is accepted.
    ok(&specula(&[
        "fit",
        s(&raw),
        "--fresnel",
        "nk",
        "--fix",
        "k=3",
        "--starts",
        "1",
    ]));
    ok(&specula(&[
        "compare",
        s(&raw),
        "--distributions",
        "beckmann,mix",
        "--fix",
        "m2=0.5",
    ]));
}

#[test]
fn a_selection_miss_lists_the_values_in_the_file() {
    let dir = tempfile::tempdir().unwrap();
    // The demo file: samples and θi listed (today: "no curve matches the selection").
    let data = small_demo(dir.path());
    let err = fail(&specula(&["fit", s(&data), "--sample", "9#"]));
    assert!(err.contains("1#, 2#, 3#, 4#"), "{err}");
    let err = fail(&specula(&["fit", s(&data), "--theta-i", "20"]));
    assert!(err.contains("10, 30"), "{err}");
    let png = dir.path().join("x.png");
    let err = fail(&specula(&[
        "plot",
        s(&data),
        "--figure",
        "1",
        "--sample",
        "5#",
        "--out",
        s(&png),
    ]));
    assert!(err.contains("1#, 2#, 3#, 4#"), "{err}");
    // A raw file: θi 41.4 by its `# theta_i` line, λ by --lambda.
    let raw = raw_file(dir.path(), "scan.txt", true, false);
    let err = fail(&specula(&["fit", s(&raw), "--theta-i", "41"]));
    assert!(err.contains("θi 41°") && err.contains("41.4"), "{err}");
    let err = fail(&specula(&[
        "compare",
        s(&raw),
        "--lambda",
        "633",
        "--wavelength",
        "1500",
    ]));
    assert!(err.contains("λ 1500 nm") && err.contains("633"), "{err}");
    let p = dir.path().join("p.txt");
    let text = std::fs::read_to_string(&raw).unwrap();
    std::fs::write(&p, format!("# polarization = p\n{text}")).unwrap();
    let err = fail(&specula(&["fit", s(&p), "--pol", "s"]));
    assert!(err.contains("no s curve") && err.contains(": p"), "{err}");
}

#[test]
fn eval_takes_lambda_and_theta_i_from_the_fit_document() {
    let dir = tempfile::tempdir().unwrap();
    let data = small_demo(dir.path());
    // Aluminium from the Rakić table: the model depends on λ.
    let fit_json = dir.path().join("fit.json");
    let out = ok(&specula(&[
        "fit",
        s(&data),
        "--sample",
        "2#",
        "--pol",
        "s",
        "--wavelength",
        "1500",
        "--theta-i",
        "30",
        "--fresnel",
        "al-rakic",
        "--json",
    ]));
    std::fs::write(&fit_json, &out).unwrap();
    let v: Value = serde_json::from_str(&out).unwrap();
    let params: ModelParams = serde_json::from_value(v["fits"][0]["params"].clone()).unwrap();
    let model = Model::new(params).unwrap();
    let brdf = |e: &Value| -> Vec<f64> {
        e["points"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["brdf_sr"].as_f64().unwrap())
            .collect()
    };
    let e: Value = serde_json::from_str(&ok(&specula(&[
        "eval",
        "--model",
        s(&fit_json),
        "--theta-r",
        "0,20,29,45",
        "--pol",
        "s",
        "--json",
    ])))
    .unwrap();
    assert_eq!(e["lambda_nm"], 1500.0);
    assert_eq!(e["theta_i_deg"], 30.0);
    let want: Vec<f64> = [0.0, 20.0, 29.0, 45.0]
        .iter()
        .map(|&tr| {
            model
                .eval_in_plane(30.0, tr, 1500.0, Polarization::S)
                .unwrap()
        })
        .collect();
    assert_eq!(brdf(&e), want);
    // --wavelength and --theta-i still override.
    let e: Value = serde_json::from_str(&ok(&specula(&[
        "eval",
        "--model",
        s(&fit_json),
        "--theta-r",
        "0,20",
        "--wavelength",
        "2200",
        "--theta-i",
        "10",
        "--pol",
        "s",
        "--json",
    ])))
    .unwrap();
    let want: Vec<f64> = [0.0, 20.0]
        .iter()
        .map(|&tr| {
            model
                .eval_in_plane(10.0, tr, 2200.0, Polarization::S)
                .unwrap()
        })
        .collect();
    assert_eq!(brdf(&e), want);
    assert_ne!(
        want[1],
        model
            .eval_in_plane(10.0, 20.0, 1500.0, Polarization::S)
            .unwrap()
    );
    // Bare parameters record no λ: bad input naming --wavelength.
    let bare = dir.path().join("model.json");
    std::fs::write(&bare, serde_json::to_string(&params).unwrap()).unwrap();
    let err = fail(&specula(&[
        "eval",
        "--model",
        s(&bare),
        "--theta-i",
        "30",
        "--theta-r",
        "10",
    ]));
    assert!(err.contains("--wavelength"), "{err}");
    let err = fail(&specula(&[
        "eval",
        "--model",
        s(&bare),
        "--wavelength",
        "1500",
        "--theta-r",
        "10",
    ]));
    assert!(err.contains("--theta-i"), "{err}");
}

#[test]
fn a_monochrome_bsdf_without_a_wavelength_says_how_to_give_one() {
    let dir = tempfile::tempdir().unwrap();
    let bsdf = dir.path().join("scan.bsdf");
    std::fs::write(
        &bsdf,
        "Source Measured\nSymmetry PlaneSymmetrical\nSpectralContent Monochrome\nScatterType BRDF\n\
         SampleRotation 1\n0\nAngleOfIncidence 1\n30\nScatterAzimuth 2\n0 180\nScatterRadial 3\n\
         0 5 10\n\nMonochrome\nDataBegin\n1 0.5 0.1\n1 0.5 0.1\nDataEnd\n",
    )
    .unwrap();
    let out = dir.path().join("scan.csv");
    let err = fail(&specula(&["convert", s(&bsdf), s(&out)]));
    assert!(
        err.contains("no wavelength")
            && err.contains("#specula lambda_nm 1550")
            && err.contains("(command line: --lambda NM)"),
        "{err}"
    );
    assert!(!err.contains("ZemaxReadOptions"), "{err}");
    ok(&specula(&[
        "convert",
        s(&bsdf),
        s(&out),
        "--lambda",
        "1310",
    ]));
    assert!(std::fs::read_to_string(&out).unwrap().contains(",1310,"));
}
