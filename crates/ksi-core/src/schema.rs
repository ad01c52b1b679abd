//! JSON Schema validation of the session files against `schemas/*.schema.json`.
//!
//! The schemas are embedded at build time, so the validator always checks what the repository
//! documents. Validation uses the `jsonschema` crate; the first error is reported with the JSON
//! pointer of the field at fault.

use std::path::Path;
use std::sync::OnceLock;

use serde_json::Value;

use crate::error::{CoreError, Result};

/// The session.json schema text.
pub const SESSION_SCHEMA: &str = include_str!("../../../schemas/session.schema.json");
/// The per-image annotations schema text.
pub const ANNOTATIONS_SCHEMA: &str = include_str!("../../../schemas/annotations.schema.json");

/// Which document kind to validate.
#[derive(Debug, Clone, Copy)]
pub enum SchemaKind {
    /// `session.json`.
    Session,
    /// `annotations/<stem>.json`.
    Annotations,
}

fn validator(kind: SchemaKind) -> &'static jsonschema::Validator {
    static SESSION: OnceLock<jsonschema::Validator> = OnceLock::new();
    static ANNOT: OnceLock<jsonschema::Validator> = OnceLock::new();
    let (cell, text) = match kind {
        SchemaKind::Session => (&SESSION, SESSION_SCHEMA),
        SchemaKind::Annotations => (&ANNOT, ANNOTATIONS_SCHEMA),
    };
    cell.get_or_init(|| {
        // The schemas are part of this crate and covered by tests: failing here is a build defect.
        let schema: Value = serde_json::from_str(text).expect("embedded schema is valid JSON");
        jsonschema::validator_for(&schema).expect("embedded schema compiles")
    })
}

/// Parses `bytes` as JSON, naming line and column on syntax errors.
pub fn parse_json(bytes: &[u8], path: &Path) -> Result<Value> {
    serde_json::from_slice(bytes).map_err(|e| CoreError::Json {
        path: path.to_path_buf(),
        message: format!("invalid JSON at line {} column {}: {e}", e.line(), e.column()),
    })
}

/// Validates a parsed document; the error names the field (JSON pointer) of the first violation.
pub fn validate(kind: SchemaKind, value: &Value, path: &Path) -> Result<()> {
    let v = validator(kind);
    let mut errors: Vec<_> = v.iter_errors(value).collect();
    if errors.is_empty() {
        return Ok(());
    }
    // Report the deepest error: it names the most specific field.
    errors.sort_by_key(|e| std::cmp::Reverse(e.instance_path.as_str().matches('/').count()));
    let e = &errors[0];
    let field = e.instance_path.as_str().to_string();
    Err(CoreError::Schema { path: path.to_path_buf(), field: if field.is_empty() { "/".into() } else { field }, message: e.to_string() })
}

/// Parses, validates and deserialises a document of the given kind.
pub fn load<T: serde::de::DeserializeOwned>(kind: SchemaKind, bytes: &[u8], path: &Path) -> Result<T> {
    let value = parse_json(bytes, path)?;
    validate(kind, &value, path)?;
    serde_json::from_value(value).map_err(|e| CoreError::Json { path: path.to_path_buf(), message: e.to_string() })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_schemas_compile() {
        let _ = validator(SchemaKind::Session);
        let _ = validator(SchemaKind::Annotations);
    }

    #[test]
    fn syntax_error_has_line_and_column() {
        let e = parse_json(b"{\n  \"a\": ,\n}", Path::new("x.json")).expect_err("bad");
        assert!(e.to_string().contains("line 2 column"), "{e}");
    }
}
