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

impl crate::Engine {
    /// Scan `scan_id`'s stored points in `format` (a `not_found` error when
    /// there is no such scan), read and written on a blocking thread.
    pub async fn export(
        &self,
        scan_id: &str,
        format: ExportFormat,
    ) -> Result<Vec<u8>, specula_protocol::ProtocolError> {
        let (dir, run) = self.run_file(scan_id)?;
        let (done, sample) = (run.done, run.plan.sample);
        let internal = |e: String| {
            specula_protocol::ProtocolError::new(specula_protocol::ErrorCode::Internal, e)
        };
        tokio::task::spawn_blocking(move || {
            let points =
                crate::store::read_points(&dir, 0, done, u64::MAX).map_err(|e| e.to_string())?;
            export(&sample, &points, format).map_err(|e| e.to_string())
        })
        .await
        .map_err(|e| internal(e.to_string()))?
        .map_err(internal)
    }
}
