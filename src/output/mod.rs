//! Tables: Parquet files (the only module that imports polars, so polars'
//! API churn stays here), and the text and JSON forms a terminal or a CI
//! job reads.

pub mod aggregate;
pub mod atomic;
pub mod manifest;
mod pages;
pub mod parquet;
pub mod read;
pub mod runs;
pub mod text;

use std::path::PathBuf;

/// A table could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// A filesystem operation failed.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// polars could not build, write or read a table.
    #[error("{path}: {message}")]
    Table {
        /// The file.
        path: PathBuf,
        /// polars' message.
        message: String,
    },
    /// A file is not what drivesweep wrote (wrong columns, corrupt, ...).
    #[error("{path}: {message}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
}

impl OutputError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        OutputError::Io {
            path: path.into(),
            source,
        }
    }

    pub(crate) fn table(path: impl Into<PathBuf>, e: impl std::fmt::Display) -> Self {
        OutputError::Table {
            path: path.into(),
            message: e.to_string(),
        }
    }
}

/// A table column that takes `values` as they are: `Column::new` copies
/// them, and a copy is fresh pages to fault in.
pub(crate) fn owned_column<T>(
    name: polars::prelude::PlSmallStr,
    values: Vec<T>,
) -> polars::prelude::Column
where
    polars::prelude::Series: polars::prelude::NamedFromOwned<Vec<T>>,
{
    use polars::prelude::{IntoColumn, NamedFromOwned, Series};
    Series::from_vec(name, values).into_column()
}
