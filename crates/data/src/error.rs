//! Located errors, warnings and the read report.

use crate::dataset::Dataset;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt;

/// An error while reading or writing a dataset file.
///
/// Every error says where (file, line, column, field) as far as the format allows,
/// and what is wrong. `column` is the 1-based field number on the line for
/// delimited text formats (CSV, column files, ASTM, Zemax token lists) and the
/// 1-based character column for JSON. Display:
/// `data.csv:17:3: field "theta_r_deg": expected a number, found "abc"`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DataError {
    /// The file's path or name (as given to the reader).
    pub file: Option<String>,
    /// 1-based line number.
    pub line: Option<u64>,
    /// 1-based column (see the type's documentation).
    pub column: Option<u64>,
    /// The field (column name, header keyword, JSON key) concerned.
    pub field: Option<String>,
    /// What is wrong.
    pub message: String,
}

impl DataError {
    /// An error with only a message.
    pub fn new(message: impl Into<String>) -> Self {
        DataError {
            file: None,
            line: None,
            column: None,
            field: None,
            message: message.into(),
        }
    }
    /// Sets the file name.
    pub fn in_file(mut self, file: &str) -> Self {
        self.file = Some(file.to_string());
        self
    }
    /// Sets the line.
    pub fn at_line(mut self, line: u64) -> Self {
        self.line = Some(line);
        self
    }
    /// Sets the line and column.
    pub fn at(mut self, line: u64, column: u64) -> Self {
        self.line = Some(line);
        self.column = Some(column);
        self
    }
    /// Sets the column.
    pub fn at_column(mut self, column: u64) -> Self {
        self.column = Some(column);
        self
    }
    /// Sets the field.
    pub fn with_field(mut self, field: &str) -> Self {
        self.field = Some(field.to_string());
        self
    }
    /// Sets the file name if none is set yet.
    pub(crate) fn or_file(mut self, file: &str) -> Self {
        if self.file.is_none() {
            self.file = Some(file.to_string());
        }
        self
    }
}

impl fmt::Display for DataError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.file.as_deref().unwrap_or("<input>"))?;
        if let Some(l) = self.line {
            write!(f, ":{l}")?;
            if let Some(c) = self.column {
                write!(f, ":{c}")?;
            }
        }
        f.write_str(": ")?;
        if let Some(field) = &self.field {
            write!(f, "field \"{field}\": ")?;
        }
        f.write_str(&self.message)
    }
}

impl std::error::Error for DataError {}

/// Kinds of suspicious but accepted content. Each is counted in [`ReadReport`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WarningKind {
    /// BRDF ≤ 0 (measured noise after dark subtraction can be negative).
    NonPositiveBrdf,
    /// 0 < BRDF ≤ the instrument floor given in [`ReadOptions::brdf_floor`](crate::ReadOptions::brdf_floor).
    AtInstrumentFloor,
    /// A column the reader does not know; its values are ignored.
    UnknownColumn,
    /// Two rows with the same sample, polarization, λ, θi, θr, φi and φr.
    DuplicatePoint,
    /// Content that was read but could not become a point (for example a Zemax
    /// grid cell below the horizon, or a header keyword the reader ignores).
    IgnoredContent,
}

impl WarningKind {
    /// Every kind, in the order of their declaration.
    pub const ALL: [WarningKind; 5] = [
        WarningKind::NonPositiveBrdf,
        WarningKind::AtInstrumentFloor,
        WarningKind::UnknownColumn,
        WarningKind::DuplicatePoint,
        WarningKind::IgnoredContent,
    ];

    /// The snake_case name.
    pub fn as_str(self) -> &'static str {
        match self {
            WarningKind::NonPositiveBrdf => "non_positive_brdf",
            WarningKind::AtInstrumentFloor => "at_instrument_floor",
            WarningKind::UnknownColumn => "unknown_column",
            WarningKind::DuplicatePoint => "duplicate_point",
            WarningKind::IgnoredContent => "ignored_content",
        }
    }
}

impl fmt::Display for WarningKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// One warning: where, which kind, and what.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Warning {
    /// 1-based line, when the warning concerns one line.
    pub line: Option<u64>,
    /// The kind.
    pub kind: WarningKind,
    /// What was found.
    pub message: String,
}

impl fmt::Display for Warning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.line {
            Some(l) => write!(f, "line {l}: warning [{}]: {}", self.kind, self.message),
            None => write!(f, "warning [{}]: {}", self.kind, self.message),
        }
    }
}

/// Collects warnings: every one is counted, the first `cap` of each kind are kept.
#[derive(Debug, Clone)]
pub(crate) struct Warnings {
    pub(crate) list: Vec<Warning>,
    pub(crate) counts: BTreeMap<WarningKind, u64>,
    cap: u64,
}

impl Warnings {
    pub(crate) fn new(cap: usize) -> Self {
        Warnings {
            list: Vec::new(),
            counts: BTreeMap::new(),
            cap: cap as u64,
        }
    }
    /// Warnings as another reader kept them (each kind already within its cap), to be
    /// taken in with [`Warnings::absorb`].
    pub(crate) fn kept(list: Vec<Warning>, counts: BTreeMap<WarningKind, u64>) -> Self {
        Warnings {
            list,
            counts,
            cap: u64::MAX,
        }
    }
    pub(crate) fn push(
        &mut self,
        line: Option<u64>,
        kind: WarningKind,
        message: impl FnOnce() -> String,
    ) {
        let c = self.counts.entry(kind).or_insert(0);
        *c += 1;
        if *c <= self.cap {
            self.list.push(Warning {
                line,
                kind,
                message: message(),
            });
        }
    }
    /// Takes in the warnings of a later part of the same input (lines counted from
    /// `line_offset` there): all are counted, and kept while their kind has room,
    /// as if pushed here one by one.
    pub(crate) fn absorb(&mut self, other: Warnings, line_offset: u64) {
        let before = self.counts.clone();
        let mut seen: BTreeMap<WarningKind, u64> = BTreeMap::new();
        for mut w in other.list {
            let j = seen.entry(w.kind).or_insert(0);
            *j += 1;
            if before.get(&w.kind).copied().unwrap_or(0) + *j <= self.cap {
                w.line = w.line.map(|l| l + line_offset);
                self.list.push(w);
            }
        }
        for (k, n) in other.counts {
            *self.counts.entry(k).or_insert(0) += n;
        }
    }
    pub(crate) fn into_report(self, dataset: Dataset) -> ReadReport {
        ReadReport {
            dataset,
            warnings: self.list,
            counts: self.counts,
        }
    }
}

/// The result of a successful read: the dataset and what was suspicious in it.
#[derive(Debug, Clone)]
pub struct ReadReport {
    /// The dataset.
    pub dataset: Dataset,
    /// The first [`ReadOptions::max_warnings_per_kind`](crate::ReadOptions::max_warnings_per_kind)
    /// warnings of each kind, in file order per kind.
    pub warnings: Vec<Warning>,
    /// How many warnings of each kind there were in all (kept or not).
    pub counts: BTreeMap<WarningKind, u64>,
}

impl ReadReport {
    /// The number of warnings of one kind.
    pub fn count(&self, kind: WarningKind) -> u64 {
        self.counts.get(&kind).copied().unwrap_or(0)
    }
    /// The number of warnings of every kind.
    pub fn total_warnings(&self) -> u64 {
        self.counts.values().sum()
    }
    /// A one-line summary, e.g. `1200 points, 4 samples; warnings: 3 non_positive_brdf`.
    pub fn summary(&self) -> String {
        let mut s = format!(
            "{} points, {} samples",
            self.dataset.len(),
            self.dataset.samples().len()
        );
        if self.counts.is_empty() {
            s.push_str("; no warnings");
        } else {
            s.push_str("; warnings:");
            let parts: Vec<String> = self
                .counts
                .iter()
                .map(|(k, n)| format!(" {n} {k}"))
                .collect();
            s.push_str(&parts.join(","));
        }
        s
    }
}
