//! `IndexedBuilder`: a dataset from whole columns and their stored curve index, checked in
//! steps, equals the one built by pushing the rows; bad values and wrong indexes are errors.

use specula_data::{Columns, Dataset, DatasetBuilder, IndexedBuilder, Point, Polarization, Sample};

/// Rows of two samples, both analyzers, two λ and two θi, written out of order within
/// some curves, with duplicates, σ on some rows, σ_run on others, φ outside [0, 360).
fn points() -> Vec<Point> {
    let mut out = Vec::new();
    let mut k = 0u32;
    for &lambda_nm in &[633.0, 1550.0] {
        for &theta_i_deg in &[0.0, 30.0] {
            for (sample, polarization) in [
                (0, Polarization::S),
                (1, Polarization::P),
                (0, Polarization::P),
            ] {
                for &theta_r_deg in &[10.0, -20.0, 40.0, 10.0, 5.0] {
                    k += 1;
                    out.push(Point {
                        sample,
                        theta_i_deg,
                        phi_i_deg: if k % 7 == 0 { 360.0 } else { 0.0 },
                        theta_r_deg,
                        phi_r_deg: if k % 5 == 0 { -180.0 } else { 180.0 },
                        lambda_nm,
                        polarization,
                        brdf: 0.01 * f64::from(k),
                        sigma: (k % 3 != 0).then_some(1e-4 * f64::from(k)),
                        sigma_run: (k % 4 == 0).then_some(2e-4),
                    });
                }
            }
        }
    }
    out
}

fn samples() -> Vec<Sample> {
    vec![Sample::new("A"), Sample::new("B")]
}

fn pushed(points: &[Point]) -> Dataset {
    Dataset::from_points(samples(), points.iter().copied()).unwrap()
}

/// The rows as given (not checked, φ as written) in columns.
fn columns(points: &[Point]) -> Columns {
    let f = |g: fn(&Point) -> f64| points.iter().map(g).collect::<Vec<f64>>();
    Columns {
        sample: points.iter().map(|p| p.sample).collect(),
        theta_i: f(|p| p.theta_i_deg),
        phi_i: f(|p| p.phi_i_deg),
        theta_r: f(|p| p.theta_r_deg),
        phi_r: f(|p| p.phi_r_deg),
        lambda: f(|p| p.lambda_nm),
        pol: points.iter().map(|p| p.polarization).collect(),
        brdf: f(|p| p.brdf),
        sigma: f(|p| p.sigma.unwrap_or(f64::NAN)),
        sigma_run: f(|p| p.sigma_run.unwrap_or(f64::NAN)),
    }
}

/// A dataset's curve index as the binary format stores it.
fn index(ds: &Dataset) -> (Vec<u32>, Vec<u32>) {
    let rows = ds.curves().flat_map(|c| c.rows().to_vec()).collect();
    let lens = ds.curves().map(|c| c.len() as u32).collect();
    (rows, lens)
}

fn build(cols: Columns, rows: Vec<u32>, lens: &[u32], step: usize) -> Result<Dataset, String> {
    let mut b = IndexedBuilder::new(samples(), cols, rows, lens).map_err(|e| e.message)?;
    let mut steps = 0;
    while b.done() < b.work() {
        let before = b.done();
        b.step(step).map_err(|e| e.message)?;
        assert!(b.done() > before, "every step does some work");
        steps += 1;
    }
    assert!(steps > 0 || b.is_empty());
    b.finish().map_err(|e| e.message)
}

fn curves(ds: &Dataset) -> Vec<(u16, Polarization, f64, f64, Vec<u32>)> {
    ds.curves()
        .map(|c| {
            (
                c.sample(),
                c.polarization(),
                c.lambda_nm(),
                c.theta_i_deg(),
                c.rows().to_vec(),
            )
        })
        .collect()
}

#[test]
fn columns_and_their_index_make_the_pushed_dataset_in_any_steps() {
    let pts = points();
    let want = pushed(&pts);
    assert_eq!(want.curve_count(), 12);
    assert!(!want.duplicate_rows().is_empty(), "the rows repeat θr 10°");
    assert!(want.has_sigma() && want.has_sigma_run());
    let (rows, lens) = index(&want);
    // The curves' rows are sorted by θr, not in row order: the index is not trivial.
    assert_ne!(rows, (0..pts.len() as u32).collect::<Vec<_>>());
    for step in [1, 4, 7, 100, usize::MAX] {
        let got = build(columns(&pts), rows.clone(), &lens, step).unwrap();
        assert_eq!(got, want, "step {step}");
        assert_eq!(
            got.points().collect::<Vec<_>>(),
            want.points().collect::<Vec<_>>()
        );
        assert_eq!(got.curve_count(), want.curve_count());
        assert_eq!(curves(&got), curves(&want));
        assert_eq!(got.duplicate_rows(), want.duplicate_rows());
        assert_eq!(
            got.phi_i_deg().iter().filter(|&&p| p == 360.0).count(),
            0,
            "φ normalized"
        );
    }
    // No σ_run at all: the column may be empty.
    let plain: Vec<Point> = pts
        .iter()
        .map(|p| Point {
            sigma_run: None,
            ..*p
        })
        .collect();
    let mut cols = columns(&plain);
    cols.sigma_run.clear();
    let got = build(cols, rows.clone(), &lens, 9).unwrap();
    assert_eq!(got, pushed(&plain));
    assert!(!got.has_sigma_run());
    // No rows.
    let empty = build(Columns::default(), Vec::new(), &[], 10).unwrap();
    assert!(empty.is_empty() && empty.curve_count() == 0);
}

/// A change to one row of the columns.
type Spoil = fn(&mut Columns, usize);

#[test]
fn a_bad_value_is_refused_as_a_pushed_row_is() {
    let pts = points();
    let want = pushed(&pts);
    let (rows, lens) = index(&want);
    let cases: [(usize, Spoil); 6] = [
        (3, |c, r| c.theta_i[r] = 95.0),
        (17, |c, r| c.theta_r[r] = f64::NAN),
        (40, |c, r| c.lambda[r] = -1.0),
        (41, |c, r| c.brdf[r] = f64::INFINITY),
        (42, |c, r| c.sigma[r] = -1e-3),
        (59, |c, r| c.phi_r[r] = f64::NEG_INFINITY),
    ];
    for (row, spoil) in cases {
        let mut cols = columns(&pts);
        spoil(&mut cols, row);
        let e = build(cols, rows.clone(), &lens, 8).unwrap_err();
        // The message of the pushed row.
        let mut p = pts[row];
        spoil_point(&mut p, spoil);
        let mut b = DatasetBuilder::new();
        b.add_sample(Sample::new("A")).unwrap();
        b.add_sample(Sample::new("B")).unwrap();
        let pushed = b.push(p).unwrap_err();
        assert_eq!(e, format!("row {}: {}", row + 1, pushed.message));
    }
    let mut cols = columns(&pts);
    cols.sample[30] = 2;
    let e = build(cols, rows.clone(), &lens, 1000).unwrap_err();
    assert!(e.contains("row 31: no sample with index 2"), "{e}");
}

/// `spoil` applied to one point through a one-row column set.
fn spoil_point(p: &mut Point, spoil: Spoil) {
    let mut c = columns(std::slice::from_ref(p));
    spoil(&mut c, 0);
    *p = Point {
        sample: c.sample[0],
        theta_i_deg: c.theta_i[0],
        phi_i_deg: c.phi_i[0],
        theta_r_deg: c.theta_r[0],
        phi_r_deg: c.phi_r[0],
        lambda_nm: c.lambda[0],
        polarization: c.pol[0],
        brdf: c.brdf[0],
        sigma: Some(c.sigma[0]).filter(|s| !s.is_nan()),
        sigma_run: Some(c.sigma_run[0]).filter(|s| !s.is_nan()),
    };
}

#[test]
fn an_index_that_is_not_the_rows_is_refused() {
    let pts = points();
    let want = pushed(&pts);
    let (rows, lens) = index(&want);
    let err = |rows: Vec<u32>, lens: &[u32]| build(columns(&pts), rows, lens, 5).unwrap_err();
    // Two rows of a curve swapped: out of order.
    let mut r = rows.clone();
    r.swap(0, 1);
    assert!(err(r, &lens).contains("which sorts after it"));
    // A row of another curve.
    let mut r = rows.clone();
    let first_of_1 = lens[0] as usize;
    r.swap(0, first_of_1);
    assert!(err(r, &lens).contains("another sample, polarization, λ or θi"));
    // A row past the end.
    let mut r = rows.clone();
    r[7] = 10_000;
    assert!(err(r, &lens).contains("past the file's"));
    // The first two curves swapped: not in order of first appearance.
    let (a, b) = (lens[0] as usize, lens[1] as usize);
    let mut r = rows[a..a + b].to_vec();
    r.extend_from_slice(&rows[..a]);
    r.extend_from_slice(&rows[a + b..]);
    let mut l = lens.clone();
    l.swap(0, 1);
    assert!(err(r, &l).contains("order of first appearance"));
    // Two curves merged into one: another key within the curve.
    let mut l = vec![lens[0] + lens[1]];
    l.extend_from_slice(&lens[2..]);
    assert!(err(rows.clone(), &l).contains("another sample"));
    // Lengths that do not add up, an empty curve, a truncated index.
    let mut l = lens.clone();
    l[3] += 1;
    assert!(err(rows.clone(), &l).contains("curve index"));
    let mut l = lens.clone();
    l.push(0);
    assert!(err(rows.clone(), &l).contains("curve 12 has 0 rows"));
    assert!(err(rows[..rows.len() - 1].to_vec(), &lens).contains("lists 59 rows"));
    // Unequal columns, a sample twice.
    let mut cols = columns(&pts);
    cols.lambda.pop();
    let e = IndexedBuilder::new(samples(), cols, rows.clone(), &lens)
        .unwrap_err()
        .message;
    assert!(
        e.to_string().contains("column lambda_nm has 59 rows"),
        "{e}"
    );
    let e = IndexedBuilder::new(
        vec![Sample::new("A"); 2],
        columns(&pts),
        rows.clone(),
        &lens,
    )
    .unwrap_err();
    assert!(e.to_string().contains("defined twice"), "{e}");
    // Finishing early.
    let mut b = IndexedBuilder::new(samples(), columns(&pts), rows, &lens).unwrap();
    b.step(10).unwrap();
    assert!(
        b.finish()
            .unwrap_err()
            .to_string()
            .contains("checked up to 10 of 120")
    );
}
