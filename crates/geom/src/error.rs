//! The error type of the geometry core: every variant names the file or input at fault.

use std::path::PathBuf;

/// Result alias for the geometry core.
pub type Result<T, E = GeomError> = std::result::Result<T, E>;

/// What can go wrong reading, writing or processing a mesh.
#[derive(Debug, thiserror::Error)]
pub enum GeomError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: unsupported mesh format {ext:?} (expected .obj, .ply, .off, .stl, .gltf or .glb)", path.display())]
    UnsupportedFormat { path: PathBuf, ext: String },
    #[error("{}: {message}", path.display())]
    Parse { path: PathBuf, message: String },
    #[error("{}: triangle {triangle} refers to vertex {index}, but there are only {count} vertices", path.display())]
    IndexOutOfRange {
        path: PathBuf,
        triangle: usize,
        index: i64,
        count: usize,
    },
    #[error("{}: vertex {vertex} has a non-finite {what} ({value})", path.display())]
    NonFinite {
        path: PathBuf,
        vertex: usize,
        what: String,
        value: f32,
    },
    #[error("{}: the mesh has no triangles", path.display())]
    NoTriangles { path: PathBuf },
    #[error("{pattern}: {message}")]
    Sequence { pattern: String, message: String },
    #[error("{what}: length {actual} does not match the mesh's {expected} vertices")]
    LengthMismatch {
        what: String,
        expected: usize,
        actual: usize,
    },
    #[error("sparse Cholesky of I + λL failed: {0}")]
    Factorization(String),
    #[error("{0}")]
    InvalidArgument(String),
}

impl GeomError {
    /// A parse error at `path`.
    pub fn parse(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        Self::Parse {
            path: path.into(),
            message: message.into(),
        }
    }

    /// An I/O error at `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            source,
        }
    }
}
