//! Rig descriptions are TOML files, loaded with serde. Every number carries its unit in its
//! key (`mass_kg`, `resistance_ohm`); loading a bad file says which file, which key, and
//! what was expected.

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

/// A rig file that could not be read or did not describe a valid rig.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{path}: cannot read: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// The file is not valid TOML or does not match the schema.
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser's account: line, column, key and what was expected.
        message: String,
    },
    /// The values parsed but break a rule (a negative mass, a range inverted).
    #[error("{path}: key `{key}`: {expected}")]
    Invalid {
        /// The file (or `<built-in>` for presets).
        path: PathBuf,
        /// Dotted key path, e.g. `motor.resistance_ohm`.
        key: String,
        /// What was expected instead.
        expected: String,
    },
}

/// A value that knows how to check itself after parsing.
pub trait Validate {
    /// Every rule broken, as (dotted key, what was expected); empty when valid.
    fn validate(&self, problems: &mut Vec<(String, String)>);
}

/// Parse a TOML text that claims to come from `origin` (a path, or a preset's name).
pub fn from_toml_str<T: DeserializeOwned + Validate>(
    text: &str,
    origin: &Path,
) -> Result<T, ConfigError> {
    let value: T = toml::from_str(text).map_err(|e| ConfigError::Parse {
        path: origin.to_path_buf(),
        message: e.to_string().trim_end().to_string(),
    })?;
    let mut problems = Vec::new();
    value.validate(&mut problems);
    match problems.into_iter().next() {
        None => Ok(value),
        Some((key, expected)) => Err(ConfigError::Invalid {
            path: origin.to_path_buf(),
            key,
            expected,
        }),
    }
}

/// Read and parse a TOML rig file.
pub fn load_toml<T: DeserializeOwned + Validate>(path: &Path) -> Result<T, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    from_toml_str(&text, path)
}

/// Helper for [`Validate`] impls: require `value > 0` and finite.
pub fn require_positive(problems: &mut Vec<(String, String)>, key: &str, value: f64) {
    if !(value.is_finite() && value > 0.0) {
        problems.push((
            key.to_string(),
            format!("a finite value > 0, found {value}"),
        ));
    }
}

/// Helper for [`Validate`] impls: require `value >= 0` and finite.
pub fn require_non_negative(problems: &mut Vec<(String, String)>, key: &str, value: f64) {
    if !(value.is_finite() && value >= 0.0) {
        problems.push((
            key.to_string(),
            format!("a finite value >= 0, found {value}"),
        ));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Motor {
        resistance_ohm: f64,
    }
    impl Validate for Motor {
        fn validate(&self, p: &mut Vec<(String, String)>) {
            require_positive(p, "resistance_ohm", self.resistance_ohm);
        }
    }

    #[test]
    fn parse_errors_name_file_line_and_key() {
        let err = from_toml_str::<Motor>("resistance_ohm = \"x\"\n", Path::new("rigs/a.toml"))
            .unwrap_err()
            .to_string();
        assert!(err.starts_with("rigs/a.toml: "), "{err}");
        assert!(err.contains("line 1"), "{err}");
        assert!(err.contains("resistance_ohm"), "{err}");
        let err = from_toml_str::<Motor>("resistence_ohm = 1.0\n", Path::new("b.toml"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("unknown field `resistence_ohm`"), "{err}");
    }

    #[test]
    fn rule_violations_name_the_key() {
        let err = from_toml_str::<Motor>("resistance_ohm = -1.0\n", Path::new("c.toml"))
            .unwrap_err()
            .to_string();
        assert_eq!(
            err,
            "c.toml: key `resistance_ohm`: a finite value > 0, found -1"
        );
    }

    #[test]
    fn missing_file_names_it() {
        let err = load_toml::<Motor>(Path::new("/nonexistent/rig.toml"))
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with("/nonexistent/rig.toml: cannot read"),
            "{err}"
        );
    }
}
