//! Figures and reports from Skein's run outputs (an edge crate: files in, files
//! out). Figures are drawn with plotters into SVG and PNG from the same code, with
//! a bundled font (DejaVu Sans, assets/fonts, its own licence) so no system
//! library is needed; the report is one self-contained HTML file.

pub mod data;
pub mod figures;
pub mod report;

pub use data::Run;
pub use figures::{plot_energy, plot_run, Figure};
pub use report::{write_report, ReportSection};

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("{path}: {message}")]
    Io { path: PathBuf, message: String },
    #[error("{path}: {message}")]
    Malformed { path: PathBuf, message: String },
    /// A run's output file that skein-io's reader refuses (it names the file).
    #[error(transparent)]
    Output(#[from] skein_io::IoError),
    #[error("missing {0}")]
    Missing(String),
    #[error("drawing failed: {0}")]
    Draw(String),
}

static FONT_BYTES: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");

/// Registers the bundled font under the family name the figures use (once).
pub(crate) fn register_font() -> Result<(), PlotError> {
    static DONE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *DONE.get_or_init(|| {
        plotters::style::register_font("sans-serif", plotters::style::FontStyle::Normal, FONT_BYTES)
            .is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(PlotError::Draw(
            "the bundled font could not be loaded".into(),
        ))
    }
}
