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
    let a = specula_data::read_path(&csv, None).unwrap().dataset;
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
