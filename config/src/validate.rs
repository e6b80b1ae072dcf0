//! Collecting validation problems: every one is kept, with file, field, value and what is
//! allowed, so a user fixes a scenario in one go.

use std::fmt;

/// One problem in a configuration file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConfigError {
    /// The file the value came from.
    pub file: String,
    /// Dotted path of the field, e.g. `static_obstacle[2].radius`.
    pub field: String,
    /// The offending value as written (or `-` when the field is missing).
    pub value: String,
    /// What is allowed.
    pub allowed: String,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // "-" marks a problem of the whole file (unreadable, not TOML) or of a whole table.
        match (self.field.as_str(), self.value.as_str()) {
            ("-", _) => write!(f, "{}: {}", self.file, self.allowed),
            (field, "-") => write!(f, "{}: {}: {}", self.file, field, self.allowed),
            (field, value) => write!(f, "{}: {} = {}: {}", self.file, field, value, self.allowed),
        }
    }
}

/// Every problem found in one load.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub struct ConfigErrors(pub Vec<ConfigError>);

impl fmt::Display for ConfigErrors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "{} problem(s):", self.0.len())?;
        for e in &self.0 {
            writeln!(f, "  {e}")?;
        }
        Ok(())
    }
}

/// A collector of problems for one file.
#[derive(Debug)]
pub struct Issues {
    file: String,
    /// Problems found so far.
    pub list: Vec<ConfigError>,
}

impl Issues {
    /// A collector for `file`.
    pub fn new(file: impl Into<String>) -> Self {
        Self {
            file: file.into(),
            list: Vec::new(),
        }
    }

    /// Records a problem.
    pub fn push(
        &mut self,
        field: impl Into<String>,
        value: impl fmt::Display,
        allowed: impl Into<String>,
    ) {
        self.list.push(ConfigError {
            file: self.file.clone(),
            field: field.into(),
            value: value.to_string(),
            allowed: allowed.into(),
        });
    }

    /// `v` must be a finite number.
    pub fn finite(&mut self, field: &str, v: f64) -> bool {
        if v.is_finite() {
            true
        } else {
            self.push(field, v, "a finite number");
            false
        }
    }

    /// `v` must be finite and inside `[lo, hi]`.
    pub fn range(&mut self, field: &str, v: f64, lo: f64, hi: f64) {
        if self.finite(field, v) && !(lo..=hi).contains(&v) {
            self.push(field, v, format!("a number from {lo} to {hi}"));
        }
    }

    /// `v` must be finite and `> 0`.
    pub fn positive(&mut self, field: &str, v: f64) {
        if self.finite(field, v) && v <= 0.0 {
            self.push(field, v, "a number greater than 0");
        }
    }

    /// `v` must be finite and `>= 0`.
    pub fn non_negative(&mut self, field: &str, v: f64) {
        if self.finite(field, v) && v < 0.0 {
            self.push(field, v, "a number of at least 0");
        }
    }

    /// `v` must lie in `[lo, hi]` (integers).
    pub fn int_range(&mut self, field: &str, v: u64, lo: u64, hi: u64) {
        if !(lo..=hi).contains(&v) {
            self.push(field, v, format!("a whole number from {lo} to {hi}"));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::ConfigError;

    fn e(field: &str, value: &str) -> String {
        ConfigError {
            file: "s.toml".into(),
            field: field.into(),
            value: value.into(),
            allowed: "what is allowed".into(),
        }
        .to_string()
    }

    #[test]
    fn a_problem_reads_file_field_value_and_what_is_allowed_without_placeholders() {
        assert_eq!(
            e("map.x_max", "-1"),
            "s.toml: map.x_max = -1: what is allowed"
        );
        assert_eq!(e("goal", "-"), "s.toml: goal: what is allowed");
        assert_eq!(e("-", "-"), "s.toml: what is allowed");
    }
}
