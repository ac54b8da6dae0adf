//! The CLI opens an RGL measured BSDF (`.bsdf` tensor file): `convert` lists its points on
//! the hemisphere grid, `fit --material` takes them, and bad options say what is wrong.
//! The fixture is specula-data's (`crates/data/tests/fixtures/rgl/iso.bsdf`, checked there
//! against Mitsuba 3.9.1).

use std::path::PathBuf;
use std::process::{Command, Output};

use specula_data::rgl::read_rgl;

fn specula(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_specula"))
        .args(args)
        .output()
        .expect("run specula")
}

fn fixture() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../data/tests/fixtures/rgl/iso.bsdf")
}

#[test]
fn convert_lists_the_hemisphere_points_of_an_rgl_file() {
    let dir = tempfile::tempdir().unwrap();
    let out_csv = dir.path().join("iso.csv");
    let file = fixture();
    let out = specula(&[
        "convert",
        file.to_str().unwrap(),
        out_csv.to_str().unwrap(),
        "--rgl-wavelength",
        "1550,2100",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let bsdf = read_rgl(&std::fs::read(&file).unwrap(), "iso.bsdf").unwrap();
    let text = std::fs::read_to_string(&out_csv).unwrap();
    let rows: Vec<Vec<&str>> = text
        .lines()
        .filter(|l| !l.starts_with('#'))
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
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
    let file = fixture();
    let out = specula(&[
        "fit",
        file.to_str().unwrap(),
        "--material",
        "--json",
        "--unweighted",
        "--no-curves",
        "--rgl-wavelength",
        "1800",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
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

#[test]
fn bad_rgl_options_are_input_errors() {
    let file = fixture();
    let dir = tempfile::tempdir().unwrap();
    let o = dir.path().join("x.csv");
    let out = specula(&[
        "convert",
        file.to_str().unwrap(),
        o.to_str().unwrap(),
        "--rgl-wavelength",
        "900",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("outside") && err.contains("--rgl-wavelength"),
        "{err}"
    );
    assert!(!o.exists());
    // --rgl-wavelength on a file that is not an RGL tensor file.
    let csv = dir.path().join("a.csv");
    std::fs::write(
        &csv,
        "sample,theta_i_deg,phi_i_deg,theta_r_deg,phi_r_deg,lambda_nm,polarization,brdf_sr\n\
         x,10,0,10,180,1500,s,0.5\n",
    )
    .unwrap();
    let out = specula(&[
        "convert",
        csv.to_str().unwrap(),
        o.to_str().unwrap(),
        "--rgl-wavelength",
        "1500",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("not an RGL"));
    // A truncated tensor file: the reader's error, located.
    let cut = dir.path().join("cut.bsdf");
    let bytes = std::fs::read(&file).unwrap();
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let out = specula(&["convert", cut.to_str().unwrap(), o.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("cut.bsdf") && err.contains("truncated"),
        "{err}"
    );
}
