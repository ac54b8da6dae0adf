//! Parse the demo-sized CSV: 4 samples × 2 polarizations × 241 λ × 15 θi × 117 θr
//! (≈ 3.38 M rows), generated in memory. Run: `cargo bench -p specula-data`.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use specula_data::{Format, ReadOptions, read_bytes, write};
use std::fmt::Write;

fn demo_csv() -> (Vec<u8>, usize) {
    // θr: −90..90, 1° steps within 10° of specular, 2° elsewhere (≈ 117 per curve at θi 30°).
    let mut s = String::with_capacity(200 << 20);
    s.push_str("# specula-data CSV v1\n");
    for (i, ra) in [0.465, 0.165, 0.135, 0.089].iter().enumerate() {
        let _ = writeln!(
            s,
            "#@sample {{\"id\":\"{}#\",\"material\":\"aluminium\",\"ra_um\":{ra}}}",
            i + 1
        );
    }
    s.push_str("sample,theta_i_deg,phi_i_deg,theta_r_deg,phi_r_deg,lambda_nm,polarization,brdf_sr,sigma_sr\n");
    let mut rows = 0;
    for sample in 1..=4 {
        for pol in ["s", "p"] {
            for l in 0..241 {
                let lambda = 1200 + 5 * l;
                for ti in (5..=75).step_by(5) {
                    let mut tr = -90i32;
                    let mut n = 0;
                    while tr <= 90 && n < 117 {
                        let x = (tr - ti) as f64;
                        let f = 0.02 + 3.0 * (-x * x / 40.0).exp() / sample as f64;
                        let _ = writeln!(s, "{sample}#,{ti},0,{tr},180,{lambda},{pol},{f:.6e},");
                        tr += if (tr - ti).abs() < 27 { 1 } else { 2 };
                        n += 1;
                        rows += 1;
                    }
                }
            }
        }
    }
    (s.into_bytes(), rows)
}

fn bench(c: &mut Criterion) {
    let (csv, rows) = demo_csv();
    let mut g = c.benchmark_group("parse");
    g.sample_size(10);
    g.throughput(Throughput::Elements(rows as u64));
    g.bench_function(
        format!("demo_csv_{rows}_rows_{}_MB", csv.len() >> 20),
        |b| {
            b.iter(|| {
                let r = read_bytes(&csv, "demo.csv", Some(Format::Csv), &ReadOptions::default())
                    .unwrap();
                assert_eq!(r.dataset.len(), rows);
                r
            })
        },
    );
    // The same table as JSON (the web's and the bridge's format), read back.
    let ds = read_bytes(&csv, "demo.csv", Some(Format::Csv), &ReadOptions::default())
        .unwrap()
        .dataset;
    let mut json = Vec::new();
    write(&ds, Format::Json, &mut json).unwrap();
    g.bench_function(
        format!("demo_json_{rows}_rows_{}_MB", json.len() >> 20),
        |b| {
            b.iter(|| {
                let r = read_bytes(
                    &json,
                    "demo.json",
                    Some(Format::Json),
                    &ReadOptions::default(),
                )
                .unwrap();
                assert_eq!(r.dataset.len(), rows);
                r
            })
        },
    );
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
