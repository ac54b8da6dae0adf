//! A scan's points in the explorer's formats, through `specula-data`'s
//! writers (`GET /scans/<id>/export.csv` and `.json`; columns in
//! docs/formats.md). The points become a dataset by
//! [`specula_protocol::scan_dataset`], the conversion the page's live chart
//! uses too (repeats averaged, σ of the mean).

use specula_data::DataError;
use specula_protocol::{ScanPoint, scan_dataset};

/// Which writer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExportFormat {
    Csv,
    Json,
}

/// The export file's bytes.
pub fn export(
    sample: &str,
    points: &[ScanPoint],
    format: ExportFormat,
) -> Result<Vec<u8>, DataError> {
    let ds = scan_dataset(sample, points)?;
    let mut out = Vec::new();
    match format {
        ExportFormat::Csv => specula_data::csvfmt::write_csv(&ds, &mut out)?,
        ExportFormat::Json => specula_data::json::write_json(&ds, &mut out)?,
    }
    Ok(out)
}
