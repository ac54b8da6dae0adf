//! The malformed corpus: every file in `tests/malformed/` must give its located
//! error (line, column, field, key phrase), never a panic and never a dataset.

use specula_data::{DataError, Format, ReadOptions, read_bytes, read_path};

/// (file, line, column, field, phrase in the message)
type Case = (
    &'static str,
    Option<u64>,
    Option<u64>,
    Option<&'static str>,
    &'static str,
);

const CASES: &[Case] = &[
    (
        "astm_bad_num_points.astm",
        Some(2),
        Some(2),
        Some("NUM_POINTS"),
        "must be a whole number",
    ),
    (
        "astm_data_before_vars.astm",
        Some(2),
        Some(1),
        None,
        "data row before the VARS line",
    ),
    (
        "astm_degrees_as_radians.astm",
        Some(3),
        Some(1),
        Some("theta_i"),
        "angles are read as radians",
    ),
    (
        "astm_no_vars.astm",
        Some(2),
        None,
        Some("VARS"),
        "no VARS line",
    ),
    (
        "astm_num_points_mismatch.astm",
        Some(5),
        None,
        Some("NUM_POINTS"),
        "truncated file?",
    ),
    (
        "astm_rgb.astm",
        Some(2),
        None,
        Some("VARS"),
        "colour channel",
    ),
    (
        "astm_wrong_count.astm",
        Some(4),
        Some(5),
        None,
        "expected 5 (as in VARS), found 4",
    ),
    (
        "bsdf_aoi_90.bsdf",
        Some(8),
        Some(2),
        Some("AngleOfIncidence"),
        "must be in [0, 90)",
    ),
    (
        "bsdf_bad_symmetry.bsdf",
        Some(2),
        Some(2),
        Some("Symmetry"),
        "unknown Symmetry \"Round\"",
    ),
    ("bsdf_binary.bsdf", Some(3), Some(1), None, "binary data"),
    (
        "bsdf_decreasing.bsdf",
        Some(12),
        Some(3),
        Some("ScatterRadial"),
        "must increase",
    ),
    (
        "bsdf_monochrome_no_lambda.bsdf",
        None,
        None,
        Some("lambda"),
        "no wavelength: the file's data are Monochrome; give the wavelength in the reading \
         options, or add a line `#specula lambda_nm 1550` to the file",
    ),
    (
        "bsdf_nan.bsdf",
        Some(20),
        Some(2),
        Some("data"),
        "NaN and infinity are not allowed",
    ),
    (
        "bsdf_no_dataend.bsdf",
        Some(21),
        None,
        Some("DataEnd"),
        "without DataEnd",
    ),
    (
        "bsdf_no_radial.bsdf",
        None,
        None,
        Some("ScatterRadial"),
        "no ScatterRadial list",
    ),
    (
        "bsdf_short_list.bsdf",
        Some(9),
        Some(1),
        Some("AngleOfIncidence"),
        "expected 3 values, found 2 before \"ScatterAzimuth\"",
    ),
    (
        "bsdf_text_in_data.bsdf",
        Some(18),
        Some(2),
        Some("data"),
        "expected a number, found \"abc\"",
    ),
    (
        "bsdf_too_many_values.bsdf",
        Some(22),
        Some(1),
        Some("DataEnd"),
        "too many values",
    ),
    (
        "bsdf_truncated.bsdf",
        Some(21),
        None,
        Some("data"),
        "truncated",
    ),
    (
        "bsdf_unknown_keyword.bsdf",
        Some(2),
        Some(1),
        None,
        "unknown keyword \"Symetry\"",
    ),
    (
        "cols_bad_angle_unit.txt",
        Some(1),
        None,
        Some("angles"),
        "unknown angle unit \"grad\"",
    ),
    (
        "cols_bad_directive.txt",
        Some(2),
        None,
        Some("theta_i"),
        "expected a number, found \"abc\"",
    ),
    ("cols_empty.txt", Some(1), None, None, "empty file"),
    (
        "cols_header_only.txt",
        Some(1),
        None,
        None,
        "no data rows after the header",
    ),
    (
        "cols_no_header_4cols.txt",
        Some(2),
        None,
        None,
        "cannot tell which of the 4 columns",
    ),
    (
        "cols_no_lambda.txt",
        Some(3),
        None,
        Some("lambda"),
        "no wavelength",
    ),
    (
        "cols_no_theta_i.txt",
        Some(3),
        None,
        Some("theta_i"),
        "no θi",
    ),
    (
        "cols_radians_out_of_range.txt",
        Some(5),
        Some(1),
        Some("theta_r"),
        "θr must be in [-90, 90]",
    ),
    (
        "cols_text_in_number.txt",
        Some(4),
        Some(2),
        Some("brdf"),
        "expected a number, found \"x2\"",
    ),
    (
        "cols_wrong_count.txt",
        Some(6),
        Some(2),
        None,
        "expected 2 (as in the header), found 1",
    ),
    (
        "csv_bad_header.csv",
        Some(1),
        None,
        Some("theta_i_deg"),
        "required column \"theta_i_deg\" is missing",
    ),
    (
        "csv_bad_polarization.csv",
        Some(3),
        Some(4),
        Some("polarization"),
        "expected s, p or unpolarized, found \"q\"",
    ),
    (
        "csv_bad_sample_meta.csv",
        Some(2),
        None,
        None,
        "bad #@sample line: invalid type",
    ),
    ("csv_binary.csv", Some(1), Some(1), None, "binary data"),
    (
        "csv_duplicate_column.csv",
        Some(1),
        Some(4),
        Some("theta_r_deg"),
        "appears twice",
    ),
    ("csv_empty.csv", Some(1), None, None, "empty file"),
    (
        "csv_inf.csv",
        Some(5),
        Some(3),
        Some("lambda_nm"),
        "found \"inf\" (NaN and infinity are not allowed)",
    ),
    (
        "csv_invalid_utf8_number.csv",
        Some(3),
        Some(5),
        None,
        "binary data: invalid UTF-8",
    ),
    (
        "csv_lambda_zero.csv",
        Some(2),
        Some(3),
        Some("lambda_nm"),
        "λ must be a finite number > 0 nm, found 0",
    ),
    (
        "csv_missing_header.csv",
        Some(1),
        None,
        Some("theta_i_deg"),
        "is the header missing?",
    ),
    (
        "csv_nan.csv",
        Some(2),
        Some(4),
        Some("brdf_sr"),
        "found \"NaN\"",
    ),
    (
        "csv_negative_theta_i.csv",
        Some(2),
        Some(1),
        Some("theta_i_deg"),
        "θi must be in [0, 90) degrees, found -5",
    ),
    ("csv_only_comments.csv", Some(3), None, None, "empty file"),
    (
        "csv_sample_conflict.csv",
        Some(3),
        Some(2),
        Some("material"),
        "has material \"Cu\" here but \"Al\" earlier",
    ),
    (
        "csv_sigma_negative.csv",
        Some(3),
        Some(5),
        Some("sigma_sr"),
        "σ must be a finite number > 0, found -0.1",
    ),
    (
        "csv_text_in_number.csv",
        Some(3),
        Some(2),
        Some("theta_r_deg"),
        "expected a number, found \"abc\"",
    ),
    (
        "csv_theta_i_90.csv",
        Some(2),
        Some(1),
        Some("theta_i_deg"),
        "θi must be in [0, 90) degrees, found 90",
    ),
    (
        "csv_theta_r_beyond.csv",
        Some(3),
        Some(2),
        Some("theta_r_deg"),
        "θr must be in [-90, 90] degrees, found -95",
    ),
    (
        "csv_too_many_fields.csv",
        Some(4),
        Some(5),
        None,
        "expected 4 (as in the header), found 5",
    ),
    (
        "csv_truncated.csv",
        Some(4),
        Some(3),
        Some("lambda_nm"),
        "expected 4 (as in the header), found 2",
    ),
    (
        "csv_unterminated_quote.csv",
        Some(3),
        None,
        None,
        "unterminated quoted field",
    ),
    (
        "csv_wrong_field_count.csv",
        Some(3),
        Some(4),
        Some("brdf_sr"),
        "expected 4 (as in the header), found 3",
    ),
    (
        "json_missing_field.json",
        Some(3),
        Some(3),
        Some("brdf_sr"),
        "point 1: missing field `brdf_sr`",
    ),
    (
        "json_out_of_range.json",
        Some(4),
        Some(4),
        Some("theta_i_deg"),
        "point 2: θi must be in [0, 90)",
    ),
    (
        "json_syntax.json",
        Some(3),
        Some(29),
        None,
        "expected `,` or `}`",
    ),
    (
        "json_truncated.json",
        Some(3),
        Some(26),
        None,
        "EOF while parsing",
    ),
    (
        "json_unknown_key.json",
        Some(2),
        Some(1),
        Some("theta"),
        "unknown field `theta`",
    ),
    (
        "json_wrong_format_tag.json",
        None,
        None,
        Some("format"),
        "expected \"specula-dataset\"",
    ),
    (
        "json_wrong_type.json",
        Some(2),
        Some(68),
        Some("brdf_sr"),
        "invalid type: string \"high\", expected f64",
    ),
];

fn hint(file: &str) -> Format {
    match file.split('_').next().unwrap_or("") {
        "csv" => Format::Csv,
        "cols" => Format::Columns,
        "json" => Format::Json,
        "bsdf" => Format::ZemaxBsdf,
        _ => Format::Astm,
    }
}

fn dir() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/malformed")
}

fn check(file: &str, e: &DataError, case: &Case) {
    let (_, line, col, field, phrase) = *case;
    assert_eq!(e.line, line, "{file}: line of {e}");
    assert_eq!(e.column, col, "{file}: column of {e}");
    assert_eq!(e.field.as_deref(), field, "{file}: field of {e}");
    assert!(
        e.message.contains(phrase),
        "{file}: message {e:?} lacks {phrase:?}"
    );
    assert!(
        e.file.as_deref().is_some_and(|f| f.ends_with(file)),
        "{file}: file of {e}"
    );
}

#[test]
fn every_malformed_file_gives_its_located_error() {
    for case in CASES {
        let file = case.0;
        let path = dir().join(file);
        let bytes = std::fs::read(&path).unwrap();
        assert!(bytes.len() <= 4096, "{file} is small");
        let e = read_bytes(&bytes, file, Some(hint(file)), &ReadOptions::default())
            .err()
            .unwrap_or_else(|| panic!("{file}: read without error"));
        check(file, &e, case);
        // The same through the path API with the format detected.
        if !matches!(file, "csv_bad_header.csv" | "csv_missing_header.csv") {
            let e = read_path(&path, None)
                .err()
                .unwrap_or_else(|| panic!("{file}: read_path without error"));
            check(file, &e, case);
        }
    }
}

#[test]
fn the_corpus_is_complete() {
    let mut on_disk: Vec<String> = std::fs::read_dir(dir())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    on_disk.sort();
    let mut listed: Vec<String> = CASES.iter().map(|c| c.0.to_string()).collect();
    listed.sort();
    assert_eq!(on_disk, listed);
    assert!(CASES.len() >= 30);
}

#[test]
fn display_format() {
    let bytes = std::fs::read(dir().join("csv_text_in_number.csv")).unwrap();
    let e = read_bytes(&bytes, "data.csv", None, &ReadOptions::default()).unwrap_err();
    assert_eq!(
        e.to_string(),
        "data.csv:3:2: field \"theta_r_deg\": expected a number, found \"abc\""
    );
}

#[test]
fn detected_csv_without_project_header_reads_as_columns() {
    // A .csv whose header is not the project's goes to the column reader, whose
    // error names what it could not find.
    let e = read_path(dir().join("csv_bad_header.csv"), None).unwrap_err();
    assert_eq!(e.line, Some(1));
    assert!(e.message.contains("no column for theta_r"), "{e}");
    let e = read_path(dir().join("csv_missing_header.csv"), None).unwrap_err();
    assert!(
        e.message.contains("cannot tell which of the 4 columns"),
        "{e}"
    );
}
