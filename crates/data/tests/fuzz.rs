//! Fuzz-style property tests: no reader panics on any input, and the geometry of
//! the Zemax specular coordinates round-trips.

mod common;

use proptest::prelude::*;
use specula_data::zemax::{RadialConvention, from_specular_coords, to_specular_coords};
use specula_data::{Format, ReadOptions, read_bytes, write};

const FORMATS: [Format; 6] = [
    Format::Csv,
    Format::Columns,
    Format::Json,
    Format::ZemaxBsdf,
    Format::Astm,
    Format::Binary,
];

fn seeds() -> Vec<Vec<u8>> {
    let ds = common::paper_like().subset(&(0..40).collect::<Vec<u32>>());
    let mut v = Vec::new();
    for f in [Format::Csv, Format::Columns, Format::Json, Format::Binary] {
        let mut b = Vec::new();
        write(&ds, f, &mut b).unwrap();
        v.push(b);
    }
    v.push(
        b"Source Measured\nSymmetry PlaneSymmetrical\nSpectralContent Monochrome\nScatterType BRDF\nSampleRotation 1\n0\n\
AngleOfIncidence 2\n0 30\nScatterAzimuth 2\n0 180\nScatterRadial 3\n0 5 10\n\nMonochrome\nDataBegin\nTIS 0.5\n1 0.5 0.1\n\
1 0.5 0.1\nTIS 0.4\n1 0.5 0.1\n1 0.5 0.1\nDataEnd\n#specula lambda_nm 550\n"
            .to_vec(),
    );
    v.push(b"NUM_POINTS 2\nVARS theta_i,phi_i,theta_s,phi_s,550nm\n0.1,0,0.1,3.14,0.5\n0.1,0,0.2,3.14,0.5\n".to_vec());
    v
}

fn read_all(bytes: &[u8]) {
    for f in FORMATS {
        let _ = read_bytes(bytes, "fuzz", Some(f), &ReadOptions::default());
    }
    let _ = read_bytes(bytes, "fuzz", None, &ReadOptions::default());
    let _ = specula_data::csvfmt::scan_csv(bytes, "fuzz", &ReadOptions::default());
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
        read_all(&bytes);
    }

    #[test]
    fn mutated_valid_files_never_panic(seed in 0usize..6, edits in proptest::collection::vec((any::<u16>(), any::<u8>(), 0u8..3), 1..8)) {
        let mut b = seeds()[seed].clone();
        for (pos, byte, op) in edits {
            if b.is_empty() { break; }
            let p = pos as usize % b.len();
            match op {
                0 => b[p] = byte,
                1 => { b.insert(p, byte); }
                _ => { b.truncate(p); }
            }
        }
        read_all(&b);
    }

    /// The binary format with its checksum made right again after the edits, so
    /// that the header, the tables and the values behind the CRC check are fuzzed.
    #[test]
    fn resealed_binary_files_never_panic(edits in proptest::collection::vec((any::<u16>(), any::<u8>(), 0u8..3), 1..8)) {
        let mut b = seeds()[3].clone();
        for (pos, byte, op) in edits {
            if b.len() <= 8 { break; }
            let p = 8 + pos as usize % (b.len() - 8);
            match op {
                0 => b[p] = byte,
                1 => { b.insert(p, byte); }
                _ => { b.truncate(p.max(40)); }
            }
        }
        let n = b.len() - 4;
        let crc = crc32fast::hash(&b[..n]);
        b[n..].copy_from_slice(&crc.to_le_bytes());
        read_all(&b);
    }

    #[test]
    fn random_text_tokens_never_panic(words in proptest::collection::vec(
        prop_oneof![
            Just("DataBegin".to_string()), Just("DataEnd".to_string()), Just("TIS".to_string()),
            Just("Monochrome".to_string()), Just("ScatterRadial".to_string()), Just("AngleOfIncidence".to_string()),
            Just("VARS".to_string()), Just("NUM_POINTS".to_string()), Just("\n".to_string()), Just(",".to_string()),
            Just("# theta_i = 30\n".to_string()), Just("1e308".to_string()), Just("-0".to_string()), Just("\"".to_string()),
            any::<i32>().prop_map(|i| i.to_string()), any::<f64>().prop_map(|f| f.to_string()),
        ], 0..60)) {
        read_all(words.join(" ").as_bytes());
    }

    #[test]
    fn specular_coordinates_round_trip(
        ti in 0.0f64..89.0, pi in 0.0f64..360.0, tr in 0.0f64..89.5, pr in 0.0f64..360.0, projected in any::<bool>()
    ) {
        let conv = if projected { RadialConvention::Projected } else { RadialConvention::AngleDeg };
        let (r, a) = to_specular_coords(ti, pi, tr, pr, conv);
        let (t2, p2) = from_specular_coords(ti, pi, r, a, conv).expect("above the horizon");
        // Compare directions (the in-plane convention may flip the sign of θr).
        let d = |t: f64, p: f64| {
            let (st, ct) = t.to_radians().sin_cos();
            let (sp, cp) = p.to_radians().sin_cos();
            [st * cp, st * sp, ct]
        };
        let (u, v) = (d(tr, pr), d(t2, p2));
        for k in 0..3 {
            prop_assert!((u[k] - v[k]).abs() < 1e-9, "{:?} vs {:?} (r {}, a {})", u, v, r, a);
        }
    }
}
