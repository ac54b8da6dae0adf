//! RGL measured BSDFs (`.bsdf` tensor files) against Mitsuba 3.9.1's `measured` plugin, hand
//! arithmetic, their own writer and malformed files.
//!
//! The fixtures in `tests/fixtures/rgl/` (`iso.bsdf`, `aniso.bsdf`, `rgb.bsdf`,
//! `reference.json`) come from `make_reference.py` there, run by hand: it packs the files
//! with Python's `struct` (not with this crate's writer) and evaluates them with Mitsuba
//! (variants `scalar_spectral` and, for the RGB file, `scalar_rgb`).

use serde_json::Value;
use specula_data::rgl::{
    Dtype, RglBands, RglBsdf, TensorField, TensorFile, is_rgl, read_rgl, read_tensor_file,
    write_rgl, write_tensor_file,
};
use std::path::PathBuf;

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/rgl")
        .join(name)
}

fn load(name: &str) -> RglBsdf {
    let bytes = std::fs::read(fixture(name)).unwrap();
    read_rgl(&bytes, name).unwrap()
}

fn vec3(v: &Value) -> [f64; 3] {
    let a = v.as_array().unwrap();
    [0, 1, 2].map(|k| a[k].as_f64().unwrap())
}

/// Mitsuba's scalar variants compute in f32 — the directions' angles, u = √(θ/(π/2)), the
/// CDFs (summed in f64, stored in f32), the inversion and the interpolation — each step with
/// a relative error of a few f32 ulps (2⁻²⁴ ≈ 6e-8), and this crate in f64: the largest
/// difference over the 300 values is 1.35e-6 (printed by the test), about 20 f32 ulps.
/// 1e-5 leaves a factor 7 of margin and is far below what a wrong weight, a swapped axis,
/// a missed mirror or the cosine would give (≥ 1e-3; the mutation checks gave 6e-3 to 0.7).
const REL_TOL: f64 = 1e-5;

#[test]
fn eval_matches_mitsuba_measured_plugin() {
    let doc: Value =
        serde_json::from_str(&std::fs::read_to_string(fixture("reference.json")).unwrap()).unwrap();
    assert_eq!(doc["mitsuba_version"], "3.9.1");
    let iso = load("iso.bsdf");
    let aniso = load("aniso.bsdf");
    let rgb = load("rgb.bsdf");
    assert!(iso.is_isotropic() && !aniso.is_isotropic() && !rgb.is_isotropic());
    assert_eq!(rgb.bands, RglBands::Rgb);
    let cases = doc["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 80);
    let mut worst: f64 = 0.0;
    let mut n = 0;
    for c in cases {
        let wi = vec3(&c["wi"]);
        let wo = vec3(&c["wo"]);
        let want = c["fr_sr"].as_array().unwrap();
        let mitsuba = c["mitsuba_eval"].as_array().unwrap();
        for k in 0..want.len() {
            let (got, at) = match c["file"].as_str().unwrap() {
                "rgb.bsdf" => (rgb.eval_rgb(wi, wo, k), format!("channel {k}")),
                file => {
                    let l = c["wavelengths_nm"][k].as_f64().unwrap();
                    let b = if file == "iso.bsdf" { &iso } else { &aniso };
                    (b.eval(wi, wo, l), format!("λ {l}"))
                }
            };
            let got = got.unwrap_or_else(|| panic!("{c}: no value"));
            let w = want[k].as_f64().unwrap();
            let rel = (got - w).abs() / w.abs();
            worst = worst.max(rel);
            assert!(
                rel < REL_TOL,
                "{} wi {wi:?} wo {wo:?} {at}: ours {got}, Mitsuba {w} (rel {rel:e})",
                c["file"]
            );
            // Mitsuba's own value is f_r cos θo (its BSDF::eval convention).
            let m = mitsuba[k].as_f64().unwrap();
            assert!((got * wo[2] - m).abs() <= REL_TOL * m.abs());
            n += 1;
        }
    }
    assert_eq!(n, 40 * 4 + 20 * 4 + 20 * 3);
    println!("largest relative difference from Mitsuba over {n} values: {worst:e}");
}

#[test]
fn the_writer_reproduces_the_independently_packed_fixtures_byte_for_byte() {
    for name in ["iso.bsdf", "aniso.bsdf", "rgb.bsdf"] {
        let bytes = std::fs::read(fixture(name)).unwrap();
        let bsdf = read_rgl(&bytes, name).unwrap();
        let mut out = Vec::new();
        write_rgl(&bsdf, &mut out).unwrap();
        assert!(
            out == bytes,
            "{name}: written file differs from make_reference.py's"
        );
        let back = read_rgl(&out, name).unwrap();
        assert_eq!(back, bsdf);
        assert_eq!(
            bsdf.description_text(),
            "synthetic fixture (make_reference.py)"
        );
    }
    let iso = load("iso.bsdf");
    assert_eq!(
        iso.wavelengths_nm().unwrap(),
        vec![1200.0, 1550.0, 1800.0, 2400.0]
    );
    assert_eq!(iso.vndf.shape, vec![1, 4, 7, 6]);
    assert_eq!(iso.values.shape, vec![1, 4, 4, 5, 5]);
    assert!(is_rgl(
        "x.bsdf",
        &std::fs::read(fixture("iso.bsdf")).unwrap()
    ));
    assert!(!is_rgl("x.bsdf", b"#BSDF zemax\nSymmetry PlaneSymmetrical"));
    // The dataset readers (Zemax by the extension) say what the file is instead.
    let bytes = std::fs::read(fixture("iso.bsdf")).unwrap();
    let opts = specula_data::ReadOptions::default();
    for e in [
        specula_data::read_bytes(&bytes, "iso.bsdf", None, &opts).unwrap_err(),
        specula_data::read(&bytes[..], "iso.bsdf", None, &opts).unwrap_err(),
        specula_data::read_path(fixture("iso.bsdf"), None).unwrap_err(),
    ] {
        assert!(e.message.contains("RGL measured BSDF"), "{e}");
    }
}

#[test]
fn a_generic_tensor_file_round_trips_exactly() {
    let tf = TensorFile {
        fields: vec![
            TensorField::u8("bytes", &[1, 2, 3]),
            TensorField {
                name: "doubles".into(),
                dtype: Dtype::F64,
                shape: vec![2, 1],
                data: [1.5f64, -0.0]
                    .iter()
                    .flat_map(|v| v.to_le_bytes())
                    .collect(),
            },
            TensorField {
                name: "empty".into(),
                dtype: Dtype::I32,
                shape: vec![0, 4],
                data: Vec::new(),
            },
            TensorField::f32("scalar", &[], &[f32::NAN]),
        ],
    };
    let mut out = Vec::new();
    write_tensor_file(&tf, &mut out).unwrap();
    assert_eq!(&out[..12], b"tensor_file\0");
    assert_eq!(
        out.len() % 8,
        4,
        "4 bytes of the last field after an 8-byte boundary"
    );
    assert_eq!(read_tensor_file(&out, "t").unwrap(), tf);
    // Data that does not fit its shape is refused.
    let mut bad = tf.clone();
    bad.fields[0].shape = vec![4];
    let e = write_tensor_file(&bad, Vec::new()).unwrap_err();
    assert_eq!(e.field.as_deref(), Some("bytes"));
}

/// A tensor file of an RGL BSDF over fields given per name (f32 unless `description` or
/// `jacobian`).
fn rgl_file(
    vndf: (&[usize], Vec<f32>),
    spectra: (&[usize], Vec<f32>),
    wavelengths: &[f32],
    ndf: f32,
    sigma: f32,
    jacobian: u8,
) -> TensorFile {
    let s = spectra.0[3];
    TensorFile {
        fields: vec![
            TensorField::u8("description", b"hand"),
            TensorField::f32("phi_i", &[1], &[0.0]),
            TensorField::f32("theta_i", &[2], &[0.0, 1.0]),
            TensorField::f32("sigma", &[2, 2], &[sigma; 4]),
            TensorField::f32("ndf", &[2, 3], &[ndf; 6]),
            TensorField::f32("vndf", vndf.0, &vndf.1),
            TensorField::f32("luminance", &[1, 2, s, s], &vec![1.0; 2 * s * s]),
            TensorField::f32("spectra", spectra.0, &spectra.1),
            TensorField::f32("wavelengths", &[wavelengths.len()], wavelengths),
            TensorField::u8("jacobian", &[jacobian]),
        ],
    }
}

fn dir(theta_deg: f64, phi_deg: f64) -> [f64; 3] {
    let (st, ct) = theta_deg.to_radians().sin_cos();
    let (sp, cp) = phi_deg.to_radians().sin_cos();
    [st * cp, st * sp, ct]
}

#[test]
fn hand_computed_values() {
    // A uniform VNDF (its warp is the identity), spectra 0.4 at 1000 nm and 0.8 at 2000 nm
    // everywhere, D = 2, σ = 0.5: f_r cos θo = S · D / (4σ) = S.
    let uniform = (&[1usize, 2, 3, 3][..], vec![1.0f32; 18]);
    // [Nφ 1, Nθ 2, Nλ 2, 2, 2]: per θi node, λ 1000 then 2000.
    let sp: Vec<f32> = (0..2)
        .flat_map(|_| [0.4f32; 4].into_iter().chain([0.8f32; 4]))
        .collect();
    let tf = rgl_file(
        uniform.clone(),
        (&[1, 2, 2, 2, 2], sp),
        &[1000.0, 2000.0],
        2.0,
        0.5,
        1,
    );
    let b = RglBsdf::from_tensor_file(tf).unwrap();
    assert!(matches!(b.bands, RglBands::Spectral { .. }));
    // Normal incidence, θo = 60°: cos θo = 1/2; at 1250 nm S = 0.4 + 0.25 · 0.4 = 0.5, so
    // f_r = 0.5 / 0.5 = 1.
    let f = b.eval([0.0, 0.0, 1.0], dir(60.0, 30.0), 1250.0).unwrap();
    assert!((f - 1.0).abs() < 1e-6, "{f}");
    assert!((b.eval_deg(0.0, 0.0, 60.0, 30.0, 2000.0).unwrap() - 1.6).abs() < 1e-6);
    // Outside the file's wavelengths, at or below the horizon, and RGB queries: no value.
    assert_eq!(b.eval([0.0, 0.0, 1.0], dir(60.0, 0.0), 999.0), None);
    assert_eq!(b.eval([0.0, 0.0, 1.0], dir(60.0, 0.0), 2000.5), None);
    assert_eq!(b.eval([0.0, 0.0, 1.0], [1.0, 0.0, 0.0], 1500.0), None);
    assert_eq!(b.eval([0.0, 0.6, -0.8], dir(30.0, 0.0), 1500.0), None);
    assert_eq!(b.eval([0.0, 0.0, 0.0], dir(40.0, 0.0), 1500.0), None);
    assert_eq!(b.eval_rgb([0.0, 0.0, 1.0], dir(40.0, 0.0), 0), None);

    // Spectra S(x, y) = x on the warped square (columns 0 and 1): with the identity warp
    // x = u_θ(θm) = √(θm / (π/2)). Normal incidence, θo = 60°: θm = 30°, x = √(1/3); with
    // jacobian 0 f_r = x / cos θo = 2/√3.
    let ramp: Vec<f32> = (0..2 * 2).flat_map(|_| [0.0f32, 1.0, 0.0, 1.0]).collect();
    let tf = rgl_file(
        uniform,
        (&[1, 2, 2, 2, 2], ramp),
        &[1000.0, 2000.0],
        2.0,
        0.5,
        0,
    );
    let b = RglBsdf::from_tensor_file(tf).unwrap();
    let f = b.eval([0.0, 0.0, 1.0], dir(60.0, 123.0), 1500.0).unwrap();
    assert!((f - 2.0 / 3f64.sqrt()).abs() < 1e-12, "{f}");
    // θi = 40°, θo = 40° in the plane, specular side: m is the normal, x = 0.
    let f = b.eval_deg(40.0, 10.0, 40.0, 190.0, 1500.0).unwrap();
    assert!(f.abs() < 1e-7, "{f}");
}

#[test]
fn a_linear_vndf_warps_as_its_cdf() {
    // VNDF ∝ 1 + u_θ (columns 1 and 2, every row), D = 2, σ = 0.5, jacobian 1, spectra
    // S(x, y) = x: the warp's x is the CDF (u + u²/2) / 1.5 of u = u_θ(θm).
    let vndf: Vec<f32> = (0..2 * 3).flat_map(|_| [1.0f32, 2.0]).collect();
    let ramp: Vec<f32> = (0..2 * 2).flat_map(|_| [0.0f32, 1.0, 0.0, 1.0]).collect();
    let tf = rgl_file(
        (&[1, 2, 3, 2], vndf),
        (&[1, 2, 2, 2, 2], ramp),
        &[1000.0, 2000.0],
        2.0,
        0.5,
        1,
    );
    let b = RglBsdf::from_tensor_file(tf).unwrap();
    let u = (1.0f64 / 3.0).sqrt();
    let want = (u + u * u / 2.0) / 1.5 / 0.5;
    let f = b.eval([0.0, 0.0, 1.0], dir(60.0, -70.0), 1700.0).unwrap();
    assert!((f - want).abs() < 1e-12, "{f} {want}");
}

fn fixture_file(name: &str) -> TensorFile {
    read_tensor_file(&std::fs::read(fixture(name)).unwrap(), name).unwrap()
}

fn rgl_error(tf: &TensorFile) -> specula_data::DataError {
    let mut out = Vec::new();
    write_tensor_file(tf, &mut out).unwrap();
    read_rgl(&out, "bad.bsdf").unwrap_err()
}

fn set(tf: &mut TensorFile, field: TensorField) {
    let k = tf.fields.iter().position(|f| f.name == field.name).unwrap();
    tf.fields[k] = field;
}

#[test]
fn every_truncation_is_an_error_without_a_panic() {
    let bytes = std::fs::read(fixture("iso.bsdf")).unwrap();
    for n in 0..bytes.len() {
        let e = read_rgl(&bytes[..n], "cut.bsdf").unwrap_err();
        assert_eq!(e.file.as_deref(), Some("cut.bsdf"));
        assert!(e.message.contains("truncated"), "{n}: {e}");
    }
    let e = read_rgl(&bytes[..bytes.len() - 1], "cut.bsdf").unwrap_err();
    assert_eq!(e.field.as_deref(), Some("jacobian"), "{e}");
    // Extra bytes after the last field are allowed (Mitsuba maps the file and ignores them).
    let mut long = bytes.clone();
    long.extend([0u8; 5]);
    assert!(read_rgl(&long, "long.bsdf").is_ok());
}

#[test]
fn a_wrong_magic_version_or_type_is_a_clear_error() {
    let bytes = std::fs::read(fixture("iso.bsdf")).unwrap();
    let zemax = b"#BSDF\nSource Measured\nSymmetry PlaneSymmetrical\n";
    let e = read_rgl(zemax, "z.bsdf").unwrap_err();
    assert!(e.message.contains("not a tensor file"), "{e}");
    let mut v = bytes.clone();
    v[12] = 2;
    let e = read_rgl(&v, "v.bsdf").unwrap_err();
    assert!(e.message.contains("version 2.0"), "{e}");
    assert_eq!(e.field.as_deref(), Some("version"));
    // The first field's type byte: after magic, version, count, u16 name length, the name
    // "description", u16 rank.
    let mut t = bytes.clone();
    t[18 + 2 + 11 + 2] = 42;
    let e = read_rgl(&t, "t.bsdf").unwrap_err();
    assert!(e.message.contains("unknown type code 42"), "{e}");
    assert_eq!(e.field.as_deref(), Some("description"));
    // An absurd field count.
    let mut c = bytes.clone();
    c[14..18].copy_from_slice(&u32::MAX.to_le_bytes());
    assert!(
        read_rgl(&c, "c.bsdf")
            .unwrap_err()
            .message
            .contains("announces")
    );
    // A data offset inside the header.
    let mut o = bytes;
    o[18 + 2 + 11 + 2 + 1..18 + 2 + 11 + 2 + 1 + 8].copy_from_slice(&4u64.to_le_bytes());
    assert!(
        read_rgl(&o, "o.bsdf")
            .unwrap_err()
            .message
            .contains("inside the header")
    );
}

#[test]
fn bad_fields_name_the_field() {
    let base = fixture_file("iso.bsdf");
    let check = |tf: &TensorFile, field: &str, words: &str| {
        let e = rgl_error(tf);
        assert_eq!(e.field.as_deref(), Some(field), "{e}");
        assert!(e.message.contains(words), "{e}");
        assert_eq!(e.file.as_deref(), Some("bad.bsdf"));
    };
    let mut tf = base.clone();
    tf.fields.retain(|f| f.name != "sigma");
    check(&tf, "sigma", "needs the field");
    let mut nan = base.field("spectra").unwrap().f32_values().unwrap();
    nan[37] = f32::NAN;
    // Each field replaced in turn, and what the error must say.
    let cases = [
        (
            TensorField::f32("vndf", &[1, 3, 7, 6], &[1.0; 126]),
            "Nθ = 4",
        ),
        (
            TensorField::f32("luminance", &[1, 4, 4, 4], &[1.0; 64]),
            "[1, 4, 5, 5]",
        ),
        (TensorField::f32("ndf", &[1, 6], &[1.0; 6]), "2 × 2"),
        (
            TensorField::f32("wavelengths", &[4], &[1200.0, 1550.0, 1550.0, 2400.0]),
            "increase strictly",
        ),
        (
            TensorField::f32("theta_i", &[4], &[0.0, 0.35, 0.8, 1.7]),
            "outside",
        ),
        (
            TensorField::f32("spectra", &[1, 4, 4, 5, 5], &nan),
            "[0, 0, 1, 2, 2] is NaN",
        ),
        (TensorField::f32("sigma", &[3, 7], &[0.0; 21]), "> 0"),
        (
            TensorField::f32("vndf", &[1, 4, 7, 6], &[0.0; 168]),
            "integrates to 0",
        ),
        (TensorField::u8("jacobian", &[1, 1]), "shape [1]"),
    ];
    for (field, words) in cases {
        let mut tf = base.clone();
        let name = field.name.clone();
        set(&mut tf, field);
        check(&tf, &name, words);
    }
    let mut tf = base.clone();
    let mut d = tf.field("spectra").unwrap().clone();
    d.dtype = Dtype::F64;
    d.shape = vec![1, 4, 2, 5, 5];
    set(&mut tf, d);
    check(&tf, "spectra", "float32 of rank 5");
    // An anisotropic file whose φi span is no symmetry Mitsuba knows (2π / 1.5 ≈ 4.19 → 4
    // is fine; 2π / 2.5 ≈ 2.51 → 3 is not).
    let mut tf = fixture_file("aniso.bsdf");
    set(
        &mut tf,
        TensorField::f32("phi_i", &[3], &[-3.0, -2.0, -0.9]),
    );
    check(&tf, "phi_i", "not 1, 2 or 4");
    // A repeated name.
    let mut tf = base;
    tf.fields.push(TensorField::u8("jacobian", &[1]));
    let mut out = Vec::new();
    write_tensor_file(&tf, &mut out).unwrap();
    let e = read_rgl(&out, "bad.bsdf").unwrap_err();
    assert!(e.message.contains("twice"), "{e}");
}

#[test]
fn resampled_to_dataset_rows_and_a_hemisphere_image() {
    use specula_data::resample::{
        RglBand, RglSampling, SliceLabel, hemisphere_image, in_plane_slice, rgl_to_dataset,
    };
    use specula_data::rgl::rgl_sample;
    use specula_data::{Polarization, Selection};
    let iso = load("iso.bsdf");
    let at = RglSampling::hemisphere(&iso, &[1550.0, 2000.0]);
    assert_eq!(at.theta_r_deg.len() * at.phi_r_deg.len(), 1800);
    assert_eq!(at.theta_i_deg.len(), 4);
    let sample = rgl_sample("dir/iso.bsdf", &iso);
    assert_eq!(sample.id, "iso");
    let ds = rgl_to_dataset(&iso, &at, sample).unwrap();
    // Every direction above the horizon has a value: 4 θi × 1800 × 2 λ.
    assert_eq!(ds.len(), 4 * 1800 * 2);
    assert_eq!(ds.wavelengths_nm(), vec![1550.0, 2000.0]);
    let sel = Selection {
        lambda_nm: Some(2000.0),
        ..Selection::default()
    };
    let mut checked = 0;
    for c in ds.select_curves(&sel) {
        for p in c.points().step_by(97) {
            assert_eq!(p.polarization, Polarization::Unpolarized);
            let want = iso
                .eval_deg(p.theta_i_deg, 0.0, p.theta_r_deg, p.phi_r_deg, 2000.0)
                .unwrap();
            assert_eq!(p.brdf, want);
            checked += 1;
        }
    }
    assert!(checked > 60);
    // A λ outside the file: an error naming λ and the file's range.
    let bad = RglSampling::hemisphere(&iso, &[1000.0]);
    let e = rgl_to_dataset(&iso, &bad, rgl_sample("iso", &iso)).unwrap_err();
    assert!(e.message.contains("1200 to 2400"), "{e}");
    // The hemisphere image and the in-plane slice through the generic source.
    let band = RglBand {
        bsdf: &iso,
        lambda_nm: 1800.0,
    };
    let img = hemisphere_image(&band, 30.0, &[10.0, 45.0, 80.0], &[0.0, 90.0, 180.0]).unwrap();
    assert_eq!(img.missing(), 0);
    assert_eq!(
        img.value(1, 2),
        iso.eval_deg(30.0, 0.0, 45.0, 180.0, 1800.0)
    );
    let label = SliceLabel {
        sample: rgl_sample("iso", &iso),
        lambda_nm: 1800.0,
        polarization: Polarization::Unpolarized,
    };
    let sl = in_plane_slice(&band, 30.0, &[-60.0, -20.0, 20.0, 60.0], &label).unwrap();
    assert_eq!(sl.dataset.len(), 4);
    assert!(sl.missing_theta_r_deg.is_empty());
}
