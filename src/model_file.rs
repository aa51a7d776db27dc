//! The network's files: the model, versioned JSON (`"format": "springride-ann/1"`) of the
//! core's [`Model`] (its serde derives), checked by [`Model::validate`] after parsing; and the
//! training table ([`read_table`], parsed by the core's sans-IO [`parse_table`]).

use std::path::{Path, PathBuf};

use springride_core::network::model::MODEL_FORMAT;
use springride_core::network::{parse_table, Model, NetworkError, Table};

/// Errors reading or writing a model file; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum ModelFileError {
    /// The file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The text is not JSON of the model's shape.
    #[error("{}: not a springride-ann model: {source}", path.display())]
    Json {
        path: PathBuf,
        #[source]
        source: serde_json::Error,
    },
    /// The model is not valid (another format, inconsistent sizes, non-finite values).
    #[error("{}: {source}", path.display())]
    Model {
        path: PathBuf,
        #[source]
        source: NetworkError,
    },
}

impl ModelFileError {
    /// The model error, if the JSON parsed but the model is invalid.
    pub fn model_error(&self) -> Option<&NetworkError> {
        match self {
            ModelFileError::Model { source, .. } => Some(source),
            _ => None,
        }
    }
}

/// What [`from_json`] names as the file.
const TEXT: &str = "<model json>";

/// Parses and validates model JSON text (a wrong `format` is reported as such, before the
/// shape is checked).
pub fn from_json(text: &str) -> Result<Model, ModelFileError> {
    parse(text, Path::new(TEXT))
}

fn parse(text: &str, path: &Path) -> Result<Model, ModelFileError> {
    #[derive(serde::Deserialize)]
    struct Header {
        format: String,
    }
    let json = |source| ModelFileError::Json {
        path: path.to_path_buf(),
        source,
    };
    let invalid = |source| ModelFileError::Model {
        path: path.to_path_buf(),
        source,
    };
    let header: Header = serde_json::from_str(text).map_err(json)?;
    if header.format != MODEL_FORMAT {
        return Err(invalid(NetworkError::Format {
            found: header.format,
        }));
    }
    let m: Model = serde_json::from_str(text).map_err(json)?;
    m.validate().map_err(invalid)?;
    Ok(m)
}

/// Pretty JSON text of the model.
pub fn to_json(model: &Model) -> String {
    // Serialising plain structs of finite f64 and strings cannot fail.
    serde_json::to_string_pretty(model).unwrap_or_default()
}

/// Reads and validates a model JSON file.
pub fn load(path: impl AsRef<Path>) -> Result<Model, ModelFileError> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|source| ModelFileError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse(&text, path)
}

/// Writes the model JSON file.
pub fn save(model: &Model, path: impl AsRef<Path>) -> Result<(), ModelFileError> {
    let path = path.as_ref();
    std::fs::write(path, to_json(model) + "\n").map_err(|source| ModelFileError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Reads a training table file (the paper's Table 2 shape or the long CSV `analyze` writes;
/// [`parse_table`] says which rows it skips); errors name the file.
pub fn read_table(path: &Path) -> Result<Table, NetworkError> {
    let file = std::fs::File::open(path).map_err(|source| NetworkError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_table(std::io::BufReader::new(file), &path.display().to_string())
}
