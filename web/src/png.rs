//! PNG metadata the canvas does not write: the physical resolution (`pHYs`), so that a
//! chart exported at 300 dpi opens at its intended size in a paper's layout.

/// `png` with a `pHYs` chunk of `dpi` pixels per inch on both axes (PNG specification,
/// W3C 2003, §11.3.5.3: pixels per metre, unit byte 1 = metre), inserted after `IHDR`
/// (the chunk must precede the first `IDAT`); an existing `pHYs` is replaced.
///
/// # Errors
/// Bytes that are not a PNG starting with its `IHDR`, or a `dpi` that is not finite > 0.
pub fn with_dpi(png: &[u8], dpi: f64) -> Result<Vec<u8>, String> {
    const SIGNATURE: &[u8; 8] = b"\x89PNG\r\n\x1a\n";
    if !(dpi.is_finite() && dpi > 0.0) {
        return Err(format!("the resolution must be > 0 dpi, not {dpi}"));
    }
    if png.len() < 8 + 25 || &png[..8] != SIGNATURE || &png[12..16] != b"IHDR" {
        return Err("not a PNG image (no signature and IHDR chunk)".into());
    }
    let ppm = (dpi / 0.0254).round() as u32;
    let mut body = Vec::with_capacity(13);
    body.extend_from_slice(b"pHYs");
    body.extend_from_slice(&ppm.to_be_bytes());
    body.extend_from_slice(&ppm.to_be_bytes());
    body.push(1);
    let mut out = Vec::with_capacity(png.len() + 21);
    out.extend_from_slice(&png[..8 + 25]);
    out.extend_from_slice(&9u32.to_be_bytes());
    out.extend_from_slice(&body);
    out.extend_from_slice(&crc32fast::hash(&body).to_be_bytes());
    // The rest, chunk by chunk, leaving out any pHYs already there.
    let mut at = 8 + 25;
    while at + 12 <= png.len() {
        let len = u32::from_be_bytes([png[at], png[at + 1], png[at + 2], png[at + 3]]) as usize;
        let end = at
            .checked_add(12 + len)
            .filter(|&e| e <= png.len())
            .ok_or_else(|| format!("a PNG chunk at byte {at} runs past the end"))?;
        if &png[at + 4..at + 8] != b"pHYs" {
            out.extend_from_slice(&png[at..end]);
        }
        at = end;
    }
    if at != png.len() {
        return Err(format!(
            "{} stray bytes after the last PNG chunk",
            png.len() - at
        ));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 1 × 1 RGB PNG's signature and IHDR, CRC by Python's zlib.crc32, then `IEND`.
    fn tiny_png() -> Vec<u8> {
        let mut p = b"\x89PNG\r\n\x1a\n".to_vec();
        p.extend_from_slice(&13u32.to_be_bytes());
        p.extend_from_slice(b"IHDR");
        p.extend_from_slice(&[0, 0, 0, 1, 0, 0, 0, 1, 8, 2, 0, 0, 0]);
        p.extend_from_slice(&0x9077_53de_u32.to_be_bytes());
        p.extend_from_slice(&[0, 0, 0, 0]);
        p.extend_from_slice(b"IEND");
        p.extend_from_slice(&0xae42_6082_u32.to_be_bytes());
        p
    }

    #[test]
    fn a_300_dpi_phys_chunk_follows_ihdr() {
        let out = with_dpi(&tiny_png(), 300.0).unwrap();
        // 300 / 0.0254 = 11811.02 px/m = 0x2e23; the CRC by Python's zlib.crc32.
        let phys: Vec<u8> = [
            &[0, 0, 0, 9][..],
            b"pHYs",
            &[0, 0, 0x2e, 0x23, 0, 0, 0x2e, 0x23, 1],
            &0x78a5_3f76_u32.to_be_bytes(),
        ]
        .concat();
        assert_eq!(&out[33..33 + 21], &phys[..]);
        assert_eq!(&out[..33], &tiny_png()[..33]);
        assert_eq!(&out[54..], &tiny_png()[33..]);
        // Applied twice, the chunk is replaced, not repeated.
        let again = with_dpi(&out, 300.0).unwrap();
        assert_eq!(again, out);
    }

    #[test]
    fn bad_input_is_refused_with_a_reason() {
        assert!(
            with_dpi(b"GIF89a", 300.0)
                .unwrap_err()
                .contains("not a PNG")
        );
        assert!(with_dpi(&tiny_png(), 0.0).unwrap_err().contains("> 0 dpi"));
        let mut cut = tiny_png();
        cut.truncate(cut.len() - 3);
        assert!(with_dpi(&cut, 96.0).unwrap_err().contains("stray bytes"));
    }
}
