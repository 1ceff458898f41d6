//! Versioned JSON files: the schema tag is checked before anything else, then the content is
//! deserialized with the JSON path of any bad field in the error.

use serde::de::DeserializeOwned;

use crate::error::{Result, SimError};

/// Parses `text` as a `what` file of schema `schema` (the `"schema"` field).
pub fn parse_versioned<T: DeserializeOwned>(text: &str, schema: &str, what: &str) -> Result<T> {
    let value: serde_json::Value = serde_json::from_str(text).map_err(|e| SimError::Parse {
        what: what.into(),
        path: ".".into(),
        message: e.to_string(),
    })?;
    match value.get("schema") {
        Some(serde_json::Value::String(s)) if s == schema => {}
        Some(other) => {
            return Err(SimError::InvalidField {
                field: "schema".into(),
                value: other.to_string(),
                expected: format!("\"{schema}\""),
            })
        }
        None => {
            return Err(SimError::Parse {
                what: what.into(),
                path: ".".into(),
                message: "missing field `schema`".into(),
            })
        }
    }
    serde_path_to_error::deserialize(value).map_err(|e| SimError::Parse {
        what: what.into(),
        path: e.path().to_string(),
        message: e.inner().to_string(),
    })
}

/// Reads a file's text, naming the path in the error.
pub fn read_text(path: &std::path::Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|source| SimError::Io {
        path: path.display().to_string(),
        source,
    })
}
