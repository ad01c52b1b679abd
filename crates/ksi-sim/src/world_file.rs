//! `world.json`: the description of a generated world written next to the month folders.
//!
//! Takes a built [`World`](crate::World) and its [`SimConfig`]; gives a typed [`WorldDescription`]
//! (every classed object with class, track id, row, index, position and height) that is written
//! by [`write_world`](crate::write_world) and read back, validated against
//! `schemas/world.schema.json`, by [`WorldDescription::read`].

use std::path::Path;
use std::sync::OnceLock;

use serde::{Deserialize, Serialize};

use crate::SimError;
use crate::config::SimConfig;
use crate::scene::{ObjectInfo, World};

/// The `format` value of every `world.json`.
pub const WORLD_FORMAT: &str = "ksi-sim-world";
/// The file layout version written by this crate (not the world look: see `config.world_version`).
pub const WORLD_FILE_VERSION: u32 = 1;
/// The world.json schema text, embedded at build time.
pub const WORLD_SCHEMA: &str = include_str!("../../../schemas/world.schema.json");

/// Contents of `world.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldDescription {
    /// Always [`WORLD_FORMAT`].
    pub format: String,
    /// File layout version ([`WORLD_FILE_VERSION`]).
    pub version: u32,
    /// Generator name and version, e.g. `ksi-sim 0.1.0`.
    pub generator: String,
    /// The parameters the world was built from (enough to rebuild it).
    pub config: SimConfig,
    /// x of each row, metres (row `r` at `x = r * row_spacing`).
    pub rows_x: Vec<f64>,
    /// Every classed object, including the month-dependent vehicles.
    pub objects: Vec<ObjectInfo>,
}

impl WorldDescription {
    /// The description of a built world.
    pub fn of(world: &World) -> Self {
        let c = &world.config;
        Self {
            format: WORLD_FORMAT.into(),
            version: WORLD_FILE_VERSION,
            generator: concat!("ksi-sim ", env!("CARGO_PKG_VERSION")).into(),
            config: c.clone(),
            rows_x: (0..c.rows).map(|r| r as f64 * c.row_spacing).collect(),
            objects: world.infos.clone(),
        }
    }

    /// Row length in metres (rows span `y = 0 .. row_length`).
    pub fn row_length(&self) -> f64 {
        self.config.row_length
    }

    /// Writes the description atomically.
    pub fn write(&self, path: &Path) -> Result<(), SimError> {
        ksi_core::io::write_json_atomic(path, self)?;
        Ok(())
    }

    /// Reads and validates a `world.json`; errors name the file and the field at fault.
    pub fn read(path: &Path) -> Result<Self, SimError> {
        let bytes = ksi_core::io::read(path)?;
        Self::from_slice(&bytes, path)
    }

    /// Parses and validates `world.json` bytes; `path` is only used in error messages.
    pub fn from_slice(bytes: &[u8], path: &Path) -> Result<Self, SimError> {
        let value = ksi_core::schema::parse_json(bytes, path)?;
        let v = validator();
        let mut errors: Vec<_> = v.iter_errors(&value).collect();
        if !errors.is_empty() {
            errors.sort_by_key(|e| std::cmp::Reverse(e.instance_path.as_str().matches('/').count()));
            let e = &errors[0];
            let field = e.instance_path.as_str().to_string();
            return Err(SimError::Core(ksi_core::CoreError::Schema {
                path: path.to_path_buf(),
                field: if field.is_empty() { "/".into() } else { field },
                message: e.to_string(),
            }));
        }
        let d: Self = serde_json::from_value(value).map_err(|e| SimError::Output { path: path.to_path_buf(), message: e.to_string() })?;
        d.config.validate().map_err(|m| SimError::Output { path: path.to_path_buf(), message: m })?;
        Ok(d)
    }
}

fn validator() -> &'static jsonschema::Validator {
    static CELL: OnceLock<jsonschema::Validator> = OnceLock::new();
    CELL.get_or_init(|| {
        // The schema is part of this crate and covered by a test: failing here is a build defect.
        let schema: serde_json::Value = serde_json::from_str(WORLD_SCHEMA).expect("embedded world schema is valid JSON");
        jsonschema::validator_for(&schema).expect("embedded world schema compiles")
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_schema_errors_name_the_field() {
        let cfg = SimConfig { row_length: 20.0, ..SimConfig::default() };
        let d = WorldDescription::of(&World::build(&cfg));
        let dir = tempfile::tempdir().expect("tmp");
        let p = dir.path().join("world.json");
        d.write(&p).expect("write");
        let back = WorldDescription::read(&p).expect("read");
        assert_eq!(back, d);
        assert!(back.objects.iter().any(|o| o.class == ksi_core::Class::Trunk));
        let mut v: serde_json::Value = serde_json::to_value(&d).expect("value");
        v["objects"][3]["position"] = serde_json::json!([1.0]);
        let e = WorldDescription::from_slice(v.to_string().as_bytes(), &p).expect_err("short position").to_string();
        assert!(e.contains("/objects/3/position") && e.contains("world.json"), "{e}");
        let e = WorldDescription::from_slice(b"{\"format\": 1", &p).expect_err("syntax").to_string();
        assert!(e.contains("line 1"), "{e}");
    }
}
