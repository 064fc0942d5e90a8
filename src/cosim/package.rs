//! The `.fmu` archive (a zip, FMI 2.0 §2.3): `modelDescription.xml`, the shared library in
//! `binaries/linux64/`, the model file in `resources/model.toml` (which the library reads at
//! instantiation), written as stored (uncompressed) entries with fixed times, so the same
//! inputs give the same bytes.
//!
//! The shared library is the `crowntwin-fmu` crate's cdylib, built beside the `crowntwin`
//! binary (`cargo build --release -p crowntwin-fmu` puts `libcrowntwin_fmu.so` into the same
//! `target/release/`): [`locate_library`] finds it there from the running executable, whatever
//! the working directory. Embedding it in the binary at build time would need the cdylib
//! built before the binary of the package it links against (cargo's artifact dependencies
//! are unstable), so the two stay side by side; `CROWNTWIN_FMU_LIB` names another.

use super::describe::{MODEL_IDENTIFIER, model_description};
use crate::sim::model::Model;
use std::path::{Path, PathBuf};

/// The model file's name in the FMU's `resources/`.
pub const RESOURCE_MODEL: &str = "model.toml";

/// Why an FMU could not be written.
#[derive(Debug, thiserror::Error)]
pub enum PackageError {
    /// The model text.
    #[error(transparent)]
    Model(#[from] crate::sim::model::ModelError),
    /// The shared library is not where it is looked for.
    #[error(
        "the FMU's shared library {MODEL_IDENTIFIER} is not built: looked for {tried}; build it with `cargo build --release -p crowntwin-fmu` (or set CROWNTWIN_FMU_LIB)"
    )]
    NoLibrary {
        /// The paths tried.
        tried: String,
    },
    /// The output is refused by the output rule or cannot be written.
    #[error(transparent)]
    Output(#[from] crate::data::output::OutputError),
    /// Reading or writing a file.
    #[error("{path}: {cause}")]
    Io {
        /// The file.
        path: String,
        /// The cause (printed, not returned as the source).
        cause: std::io::Error,
    },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> PackageError + '_ {
    move |source| PackageError::Io {
        path: path.display().to_string(),
        cause: source,
    }
}

/// File name of the shared library on this platform.
pub fn library_file_name() -> String {
    format!("lib{MODEL_IDENTIFIER}.so")
}

/// The FMU's shared library: `CROWNTWIN_FMU_LIB`, else beside the running executable (or one
/// folder up, where test binaries in `target/release/deps` find it).
pub fn locate_library() -> Result<PathBuf, PackageError> {
    let mut tried = Vec::new();
    if let Some(p) = std::env::var_os("CROWNTWIN_FMU_LIB") {
        let p = PathBuf::from(p);
        if p.is_file() {
            return Ok(p);
        }
        tried.push(p);
    }
    if let Ok(exe) = std::env::current_exe() {
        let mut dir = exe.parent().map(Path::to_path_buf);
        for _ in 0..2 {
            let Some(d) = dir else { break };
            let p = d.join(library_file_name());
            if p.is_file() {
                return Ok(p);
            }
            tried.push(p);
            dir = d.parent().map(Path::to_path_buf);
        }
    }
    Err(PackageError::NoLibrary {
        tried: tried
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", "),
    })
}

/// Packs the FMU of `model_text` with the shared library `library` into `out` under the
/// output rule (`policy`: never onto an input, never over an existing file without
/// `--force`; written to a temporary sibling and renamed, so a failed write leaves no broken
/// FMU). Returns the model. The description is made from the text as the FMU's library will
/// read it back from its resources, so both see the same variables.
pub fn write_fmu(
    model_text: &str,
    library: &Path,
    out: &Path,
    policy: &crate::data::output::Policy,
) -> Result<Model, PackageError> {
    let model = Model::parse(model_text, RESOURCE_MODEL)?;
    let so = std::fs::read(library).map_err(io(library))?;
    let xml = model_description(&model, model_text);
    let entries: Vec<(String, &[u8])> = vec![
        ("modelDescription.xml".into(), xml.as_bytes()),
        (format!("binaries/linux64/{MODEL_IDENTIFIER}.so"), &so),
        (format!("resources/{RESOURCE_MODEL}"), model_text.as_bytes()),
    ];
    policy.write(out, &zip_stored(&entries))?;
    Ok(model)
}

/// A zip archive of stored entries (PKWARE APPNOTE 6.3: local headers, central directory, end
/// record), every entry dated 1980-01-01 00:00, mode 0644.
pub fn zip_stored(entries: &[(String, &[u8])]) -> Vec<u8> {
    const DATE: u16 = (1 << 5) | 1; // 1980-01-01
    let mut out = Vec::new();
    let mut central = Vec::new();
    for (name, data) in entries {
        let crc = crc32fast::hash(data);
        let offset = out.len() as u32;
        let (size, nlen) = (data.len() as u32, name.len() as u16);
        out.extend_from_slice(&0x0403_4b50u32.to_le_bytes());
        for v in [20u16, 0, 0, 0, DATE] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        for v in [crc, size, size] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out.extend_from_slice(&nlen.to_le_bytes());
        out.extend_from_slice(&0u16.to_le_bytes());
        out.extend_from_slice(name.as_bytes());
        out.extend_from_slice(data);

        central.extend_from_slice(&0x0201_4b50u32.to_le_bytes());
        for v in [0x031Eu16, 20, 0, 0, 0, DATE] {
            central.extend_from_slice(&v.to_le_bytes());
        }
        for v in [crc, size, size] {
            central.extend_from_slice(&v.to_le_bytes());
        }
        for v in [nlen, 0, 0, 0, 0] {
            central.extend_from_slice(&v.to_le_bytes());
        }
        central.extend_from_slice(&(0o100644u32 << 16).to_le_bytes());
        central.extend_from_slice(&offset.to_le_bytes());
        central.extend_from_slice(name.as_bytes());
    }
    let (cd_offset, cd_size, n) = (out.len() as u32, central.len() as u32, entries.len() as u16);
    out.extend_from_slice(&central);
    out.extend_from_slice(&0x0605_4b50u32.to_le_bytes());
    for v in [0u16, 0, n, n] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out.extend_from_slice(&cd_size.to_le_bytes());
    out.extend_from_slice(&cd_offset.to_le_bytes());
    out.extend_from_slice(&0u16.to_le_bytes());
    out
}
