//! Converting a rig log between CSV and MCAP (by the output's extension), never onto its
//! input and never over an existing file unless asked (the output rule, [`output::Policy`]),
//! and never dropping what it cannot carry: a column or message field that is no rig-log
//! channel is refused, not lost.

use super::output::{self, OutputError};
use super::{LoadError, load_log, mcap_io};
use std::fmt;
use std::path::{Path, PathBuf};

/// Why a log was not converted.
#[derive(Debug, thiserror::Error)]
pub enum ConvertError {
    /// The output is the input, exists without `force`, or cannot be written.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// The input cannot be read.
    #[error(transparent)]
    Load(#[from] LoadError),
    /// The MCAP output cannot be written.
    #[error(transparent)]
    Mcap(#[from] mcap_io::McapError),
    /// The input has columns that are no rig-log channel: the output would lose them.
    #[error(
        "{}: has {} that {} no rig-log channel and would be lost in the conversion: {} (the channels are {})",
        input.display(),
        if unknown.len() == 1 { "a column" } else { "columns" },
        if unknown.len() == 1 { "is" } else { "are" },
        unknown.join(", "),
        super::channels::CHANNELS.iter().map(|c| c.name).collect::<Vec<_>>().join(", ")
    )]
    Unknown {
        /// The input.
        input: PathBuf,
        /// The columns or fields that are no channel.
        unknown: Vec<String>,
    },
    /// The output's extension names no log format.
    #[error("{}: output must end in .mcap or .csv", path.display())]
    Extension {
        /// The output.
        path: PathBuf,
    },
}

/// A log converted.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Converted {
    /// The input file.
    pub input: PathBuf,
    /// The output file.
    pub output: PathBuf,
    /// Samples written.
    pub samples: usize,
    /// Gaps in the log's time.
    pub gaps: usize,
    /// What the reader recovered from a cut file, when it did.
    pub recovered: Option<String>,
}

/// Converts the log `input` into `output` (`.csv` or `.mcap`); `force` replaces an existing
/// output.
pub fn convert_log(input: &Path, output: &Path, force: bool) -> Result<Converted, ConvertError> {
    output::Policy::new([input], force).file(output)?;
    let log = load_log(input)?;
    if !log.unknown.is_empty() {
        return Err(ConvertError::Unknown {
            input: input.to_path_buf(),
            unknown: log.unknown.clone(),
        });
    }
    match output.extension().and_then(|e| e.to_str()) {
        Some("mcap") => mcap_io::write_log(&log, &[], output)?,
        Some("csv") => log.write_csv(output)?,
        _ => {
            return Err(ConvertError::Extension {
                path: output.to_path_buf(),
            });
        }
    }
    Ok(Converted {
        input: input.to_path_buf(),
        output: output.to_path_buf(),
        samples: log.len(),
        gaps: log.gaps(),
        recovered: log.meta_value("recovered").map(str::to_string),
    })
}

impl fmt::Display for Converted {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} samples, {} gaps: {} -> {}",
            self.samples,
            self.gaps,
            self.input.display(),
            self.output.display()
        )
    }
}
