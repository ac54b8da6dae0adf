//! The polarization channel of a measured point: specula-brdf's
//! [`Polarization`] (one type for the physics and the data), plus the spellings
//! the file readers accept.

pub use specula_brdf::Polarization;

/// A dense index 0, 1, 2 (S, P, Unpolarized).
pub fn polarization_index(p: Polarization) -> usize {
    match p {
        Polarization::S => 0,
        Polarization::P => 1,
        Polarization::Unpolarized => 2,
    }
}

/// Parses the spellings accepted in files (ASCII case-insensitive):
/// `s`, `te`, `perpendicular`; `p`, `tm`, `parallel`;
/// `u`, `unpolarized`, `unpolarised`, `unpol`, `none`, `n`, `avg`.
/// Writers use [`Polarization::name`]: `s`, `p`, `unpolarized`.
pub fn parse_polarization(b: &[u8]) -> Option<Polarization> {
    let b = b.trim_ascii();
    let eq = |s: &str| b.eq_ignore_ascii_case(s.as_bytes());
    if eq("s") || eq("te") || eq("perpendicular") {
        Some(Polarization::S)
    } else if eq("p") || eq("tm") || eq("parallel") {
        Some(Polarization::P)
    } else if eq("u")
        || eq("unpolarized")
        || eq("unpolarised")
        || eq("unpol")
        || eq("none")
        || eq("n")
        || eq("avg")
    {
        Some(Polarization::Unpolarized)
    } else {
        None
    }
}
