//! Streaming line reading and number parsing shared by the text readers.

use crate::error::{DataError, WarningKind, Warnings};
use std::io::BufRead;

/// Longest line accepted (bytes). Longer lines are an error, so that binary
/// garbage without newlines cannot make a reader hold the whole input.
pub(crate) const MAX_LINE: usize = 16 << 20;

/// Reads a text input line by line with 1-based line numbers, checking for
/// binary content (NUL bytes, invalid UTF-8) and overlong lines.
pub(crate) struct LineReader<'n, R> {
    r: R,
    buf: Vec<u8>,
    line: u64,
    name: &'n str,
}

impl<'n, R: BufRead> LineReader<'n, R> {
    pub(crate) fn new(r: R, name: &'n str) -> Self {
        LineReader {
            r,
            buf: Vec::with_capacity(256),
            line: 0,
            name,
        }
    }
    /// The number of the last line returned.
    pub(crate) fn line(&self) -> u64 {
        self.line
    }
    /// The next line without its line ending, or `None` at the end of the input.
    pub(crate) fn next_line(&mut self) -> Result<Option<(u64, &str)>, DataError> {
        self.buf.clear();
        let mut any = false;
        loop {
            let chunk = match self.r.fill_buf() {
                Ok(c) => c,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) => {
                    return Err(DataError::new(format!("read error: {e}"))
                        .in_file(self.name)
                        .at_line(self.line + 1));
                }
            };
            if chunk.is_empty() {
                break;
            }
            any = true;
            let (take, done) = match memchr::memchr(b'\n', chunk) {
                Some(i) => (i + 1, true),
                None => (chunk.len(), false),
            };
            if self.buf.len() + take > MAX_LINE {
                return Err(DataError::new(format!(
                    "line is longer than {} MiB; this is not a text data file",
                    MAX_LINE >> 20
                ))
                .in_file(self.name)
                .at_line(self.line + 1));
            }
            self.buf.extend_from_slice(&chunk[..take]);
            self.r.consume(take);
            if done {
                break;
            }
        }
        if !any {
            return Ok(None);
        }
        self.line += 1;
        let mut end = self.buf.len();
        if end > 0 && self.buf[end - 1] == b'\n' {
            end -= 1;
        }
        if end > 0 && self.buf[end - 1] == b'\r' {
            end -= 1;
        }
        let mut start = 0;
        if self.line == 1 && self.buf[..end].starts_with(b"\xEF\xBB\xBF") {
            start = 3;
        }
        let bytes = &self.buf[start..end];
        check_text(bytes)
            .map_err(|(col, msg)| DataError::new(msg).in_file(self.name).at(self.line, col))?;
        let s = std::str::from_utf8(bytes).map_err(|_| {
            DataError::new("invalid UTF-8")
                .in_file(self.name)
                .at_line(self.line)
        })?;
        Ok(Some((self.line, s)))
    }
}

/// Checks that a line is text: no NUL or other control bytes except tab, valid
/// UTF-8. On error returns the 1-based character column and a message.
pub(crate) fn check_text(bytes: &[u8]) -> Result<(), (u64, String)> {
    if let Some(i) = bytes
        .iter()
        .position(|&b| b < 0x20 && b != b'\t' && b != b'\r' && b != 0x0c)
    {
        let col = char_column(bytes, i);
        return Err((
            col,
            format!(
                "binary data: control byte 0x{:02x}; this is not a text data file",
                bytes[i]
            ),
        ));
    }
    if let Err(e) = std::str::from_utf8(bytes) {
        let i = e.valid_up_to();
        let col = char_column(bytes, i);
        return Err((
            col,
            "binary data: invalid UTF-8; this is not a text data file".to_string(),
        ));
    }
    Ok(())
}

fn char_column(bytes: &[u8], i: usize) -> u64 {
    let valid = match std::str::from_utf8(&bytes[..i]) {
        Ok(s) => s.chars().count(),
        Err(e) => e.valid_up_to(),
    };
    valid as u64 + 1
}

/// Shortens a field for quoting in a message.
pub(crate) fn shown(s: &str) -> String {
    let t: String = s.chars().take(40).collect();
    if t.len() < s.len() {
        format!("{t}…")
    } else {
        t
    }
}

/// Parses a finite number, with the messages.
pub(crate) fn parse_num(s: &str) -> Result<f64, String> {
    let t = s.trim();
    if t.is_empty() {
        return Err("expected a number, found an empty field".to_string());
    }
    match t.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(_) => Err(format!(
            "expected a finite number, found \"{}\" (NaN and infinity are not allowed)",
            shown(t)
        )),
        Err(_) => Err(format!("expected a number, found \"{}\"", shown(t))),
    }
}

/// Parses a finite number from bytes (CSV fields).
pub(crate) fn parse_num_bytes(b: &[u8]) -> Result<f64, String> {
    match std::str::from_utf8(b) {
        Ok(s) => parse_num(s),
        Err(_) => Err("expected a number, found bytes that are not UTF-8".to_string()),
    }
}

/// Splits a line into fields: on commas or semicolons when `delim` is given
/// (fields trimmed), otherwise on runs of whitespace. Returns (1-based field
/// number, text).
pub(crate) fn split_fields(line: &str, delim: Option<char>, out: &mut Vec<(u64, (usize, usize))>) {
    out.clear();
    match delim {
        Some(d) => {
            let mut start = 0;
            let mut n = 1;
            for (i, c) in line.char_indices() {
                if c == d {
                    out.push((n, trim_range(line, start, i)));
                    n += 1;
                    start = i + c.len_utf8();
                }
            }
            out.push((n, trim_range(line, start, line.len())));
        }
        None => {
            let mut n = 1;
            let mut start: Option<usize> = None;
            for (i, c) in line.char_indices() {
                if c.is_whitespace() {
                    if let Some(s) = start.take() {
                        out.push((n, (s, i)));
                        n += 1;
                    }
                } else if start.is_none() {
                    start = Some(i);
                }
            }
            if let Some(s) = start {
                out.push((n, (s, line.len())));
            }
        }
    }
}

fn trim_range(line: &str, a: usize, b: usize) -> (usize, usize) {
    let s = &line[a..b];
    let lead = s.len() - s.trim_start().len();
    let t = s.trim();
    (a + lead, a + lead + t.len())
}

/// Warns for BRDF ≤ 0 and at the instrument floor.
pub(crate) fn warn_brdf(w: &mut Warnings, line: Option<u64>, brdf: f64, floor: Option<f64>) {
    if brdf <= 0.0 {
        w.push(line, WarningKind::NonPositiveBrdf, || {
            format!("BRDF ≤ 0 ({brdf}); kept")
        });
    } else if let Some(f) = floor
        && brdf <= f
    {
        w.push(line, WarningKind::AtInstrumentFloor, || {
            format!("BRDF {brdf} is at or below the instrument floor {f}; kept")
        });
    }
}

/// Normalizes a header name: lowercase, spaces and dashes to `_`, Greek θ φ λ σ
/// spelled out, a trailing unit in brackets or parentheses removed and returned.
pub(crate) fn normalize_name(raw: &str) -> (String, Option<String>) {
    let mut s = raw.trim().trim_matches('"').trim().to_string();
    let mut unit = None;
    for (open, close) in [('(', ')'), ('[', ']'), ('{', '}')] {
        if s.ends_with(close)
            && let Some(i) = s.rfind(open)
        {
            unit = Some(s[i + 1..s.len() - 1].trim().to_lowercase());
            s.truncate(i);
            break;
        }
    }
    let mut out = String::with_capacity(s.len());
    for c in s.trim().chars() {
        match c {
            'θ' | 'Θ' => out.push_str("theta_"),
            'φ' | 'ϕ' | 'Φ' => out.push_str("phi_"),
            'λ' => out.push_str("lambda"),
            'σ' => out.push_str("sigma"),
            ' ' | '-' | '.' => out.push('_'),
            c => out.extend(c.to_lowercase()),
        }
    }
    while out.contains("__") {
        out = out.replace("__", "_");
    }
    let out = out.trim_matches('_').to_string();
    (out, unit)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_whitespace_and_comma() {
        let mut v = Vec::new();
        split_fields("  1  2\t3 ", None, &mut v);
        assert_eq!(v, vec![(1, (2, 3)), (2, (5, 6)), (3, (7, 8))]);
        let l = "a, b,,c";
        split_fields(l, Some(','), &mut v);
        let t: Vec<&str> = v.iter().map(|(_, (a, b))| &l[*a..*b]).collect();
        assert_eq!(t, vec!["a", "b", "", "c"]);
    }

    #[test]
    fn names() {
        assert_eq!(
            normalize_name("Theta R (deg)"),
            ("theta_r".to_string(), Some("deg".to_string()))
        );
        assert_eq!(normalize_name("θr"), ("theta_r".to_string(), None));
        assert_eq!(normalize_name("BRDF [1/sr]").0, "brdf");
    }

    #[test]
    fn numbers() {
        assert_eq!(parse_num(" 1.5e3 "), Ok(1500.0));
        assert!(
            parse_num("abc")
                .unwrap_err()
                .contains("expected a number, found \"abc\"")
        );
        assert!(parse_num("NaN").unwrap_err().contains("finite"));
        assert!(parse_num("").unwrap_err().contains("empty"));
    }
}
