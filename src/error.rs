//! The library's error type: every user-input failure names the file and the element.

use std::path::{Path, PathBuf};

/// Everything that can go wrong loading a scene, rendering or writing an image.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A glTF file is malformed or uses something eyerays does not support.
    #[error("{}: {element}: {message}", path.display())]
    Gltf {
        path: PathBuf,
        element: String,
        message: String,
    },
    /// A scene manifest (TOML) is malformed.
    #[error("{}: {element}: {message}", path.display())]
    Manifest {
        path: PathBuf,
        element: String,
        message: String,
    },
    /// An image could not be encoded or decoded.
    #[error("{}: {message}", path.display())]
    Image { path: PathBuf, message: String },
    /// A render request that cannot be satisfied (bad size, pixel outside the image, …).
    #[error("{0}")]
    Invalid(String),
    /// The render was cancelled before it finished.
    #[error("render cancelled")]
    Cancelled,
    /// The Vulkan engine failed (no library, no device, a limit exceeded, a Vulkan error).
    #[error("vulkan: {0}")]
    Gpu(String),
}

/// Result with the library's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        Error::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    pub(crate) fn gltf(
        path: &Path,
        element: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        Error::Gltf {
            path: path.to_path_buf(),
            element: element.into(),
            message: one_line(message.into()),
        }
    }

    pub(crate) fn manifest(
        path: &Path,
        element: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        Error::Manifest {
            path: path.to_path_buf(),
            element: element.into(),
            message: one_line(message.into()),
        }
    }
}

/// Error messages are one line: parsers' multi-line messages are joined with "; ".
fn one_line(m: String) -> String {
    if m.contains('\n') {
        m.lines()
            .map(str::trim)
            .filter(|l| !l.is_empty())
            .collect::<Vec<_>>()
            .join("; ")
    } else {
        m
    }
}
