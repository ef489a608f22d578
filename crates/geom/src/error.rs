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
    #[error("{}: the {} vertex has a non-finite {what} ({value})", path.display(), ordinal(*vertex + 1))]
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

/// `n` as an English ordinal ("1st", "22nd", "113th"): how messages name the n-th vertex, the
/// same whether the file counts from 1 (OBJ) or from 0 (PLY, glTF).
pub fn ordinal(n: usize) -> String {
    let suffix = match (n % 10, n % 100) {
        (_, 11..=13) => "th",
        (1, _) => "st",
        (2, _) => "nd",
        (3, _) => "rd",
        _ => "th",
    };
    format!("{n}{suffix}")
}

#[cfg(test)]
mod tests {
    use super::ordinal;

    #[test]
    fn ordinals_take_english_suffixes() {
        let named = [1, 2, 3, 4, 11, 12, 13, 21, 22, 23, 101, 111, 112].map(ordinal);
        let expected = [
            "1st", "2nd", "3rd", "4th", "11th", "12th", "13th", "21st", "22nd", "23rd", "101st",
            "111th", "112th",
        ];
        assert_eq!(named, expected);
    }
}
