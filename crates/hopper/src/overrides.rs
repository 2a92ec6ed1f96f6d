//! Building a spec from a preset, a case file and `--set` overrides: unknown keys and wrong
//! types are errors that name the key, and the result is validated as a run takes it
//! ([`Case::new`]).

use serde_json::{Map, Value};

use crate::case::Case;
use crate::error::{Error, Result};
use crate::spec::{parse_value, CaseSpec, Preset};

/// Keys a spec may have that a preset's spec leaves out of its JSON (absent by default, so
/// that the ids of the specs written before them stay the same).
const OPTIONAL_KEYS: [&str; 2] = ["warm_start", "measure_targets"];

impl CaseSpec {
    /// Builds a spec from a preset and overrides (a JSON object, e.g. parsed from TOML or
    /// `--set` pairs). Unknown keys and wrong types are errors that name the key, and so is a
    /// value out of range ([`Case::new`]).
    pub fn from_overrides(preset: Preset, overrides: &Map<String, Value>) -> Result<Self> {
        let preset = match overrides.get("preset") {
            Some(Value::String(s)) => Preset::parse(s)?,
            Some(other) => {
                return Err(Error::invalid(
                    "preset",
                    format!("must be a string, got {other}"),
                ))
            }
            None => preset,
        };
        let mut base = match serde_json::to_value(preset.spec()) {
            Ok(Value::Object(m)) => m,
            _ => return Err(Error::invalid("preset", "cannot serialise preset")),
        };
        for (k, v) in overrides {
            if !base.contains_key(k) && !OPTIONAL_KEYS.contains(&k.as_str()) {
                return Err(Error::invalid_owned(k.clone(), "unknown parameter".into()));
            }
            base.insert(k.clone(), v.clone());
        }
        let spec: CaseSpec = serde_json::from_value(Value::Object(base.clone())).map_err(|e| {
            // serde names the type, not the key: find which key fails on its own.
            let key = base
                .iter()
                .find(|(k, _)| overrides.contains_key(*k) && check_one(preset, k, &base).is_err())
                .map(|(k, _)| k.clone())
                .unwrap_or_else(|| "spec".into());
            Error::invalid_owned(key, e.to_string())
        })?;
        // Validated as a run will take it; the spec is what the caller keeps (and stores).
        Ok(Case::new(spec)?.into_spec())
    }

    /// Parses a TOML or JSON case file (by content), then applies `--set KEY=VALUE` pairs.
    pub fn from_file_and_sets(
        preset: Option<Preset>,
        file_text: Option<&str>,
        sets: &[(String, String)],
    ) -> Result<Self> {
        let mut over = Map::new();
        if let Some(text) = file_text {
            let t = text.trim_start();
            let v: Value = if t.starts_with('{') {
                serde_json::from_str(text)
                    .map_err(|e| Error::invalid("case file", format!("JSON: {e}")))?
            } else {
                let tv: toml::Value = toml::from_str(text)
                    .map_err(|e| Error::invalid("case file", format!("TOML: {e}")))?;
                serde_json::to_value(tv).map_err(|e| Error::invalid("case file", e.to_string()))?
            };
            match v {
                Value::Object(m) => over.extend(m),
                _ => return Err(Error::invalid("case file", "must be a table of parameters")),
            }
        }
        if let Some(p) = preset {
            over.insert("preset".into(), Value::String(p.name().into()));
        }
        for (k, v) in sets {
            over.insert(k.clone(), parse_value(v));
        }
        Self::from_overrides(preset.unwrap_or(Preset::Quick), &over)
    }
}

fn check_one(
    preset: Preset,
    key: &str,
    merged: &Map<String, Value>,
) -> std::result::Result<(), ()> {
    let mut base = match serde_json::to_value(preset.spec()) {
        Ok(Value::Object(m)) => m,
        _ => return Err(()),
    };
    if let Some(v) = merged.get(key) {
        base.insert(key.to_string(), v.clone());
    }
    serde_json::from_value::<CaseSpec>(Value::Object(base))
        .map(|_| ())
        .map_err(|_| ())
}
