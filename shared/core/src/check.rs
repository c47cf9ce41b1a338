//! Validation of configuration and scenario values. Every error names the full key (e.g.
//! `guidance.r_m`) and the allowed range, so a person can fix the file without reading code.

use std::fmt;

/// One invalid value.
#[derive(Debug, Clone, PartialEq)]
pub struct InvalidValue {
    /// Dotted key, e.g. `guidance.r_m`.
    pub key: String,
    /// What is allowed and what was found, e.g. `must be > 0 (got -1)`.
    pub message: String,
}

impl fmt::Display for InvalidValue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.key, self.message)
    }
}

/// Every invalid value of one file, in the order found.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub struct InvalidValues(pub Vec<InvalidValue>);

impl fmt::Display for InvalidValues {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, e) in self.0.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(f, "{e}")?;
        }
        Ok(())
    }
}

/// Collects invalid values under a key prefix (`section.`).
#[derive(Debug, Default)]
pub struct Checker {
    prefix: String,
    errors: Vec<InvalidValue>,
}

impl Checker {
    pub fn new() -> Self {
        Self::default()
    }

    /// A checker whose keys are `prefix.key`.
    pub fn section(&mut self, prefix: &str, f: impl FnOnce(&mut Checker)) {
        let mut sub = Checker {
            prefix: self.key(prefix),
            errors: Vec::new(),
        };
        f(&mut sub);
        self.errors.append(&mut sub.errors);
    }

    fn key(&self, key: &str) -> String {
        if self.prefix.is_empty() {
            key.to_string()
        } else {
            format!("{}.{}", self.prefix, key)
        }
    }

    /// Records an error at `key`.
    pub fn fail(&mut self, key: &str, message: impl Into<String>) {
        self.errors.push(InvalidValue {
            key: self.key(key),
            message: message.into(),
        });
    }

    /// `value` finite and > 0.
    pub fn positive(&mut self, key: &str, value: f64) {
        if !(value.is_finite() && value > 0.0) {
            self.fail(key, format!("must be a finite number > 0 (got {value})"));
        }
    }

    /// `value` finite and ≥ 0.
    pub fn non_negative(&mut self, key: &str, value: f64) {
        if !(value.is_finite() && value >= 0.0) {
            self.fail(key, format!("must be a finite number >= 0 (got {value})"));
        }
    }

    /// `value` finite, in [lo, hi].
    pub fn in_range(&mut self, key: &str, value: f64, lo: f64, hi: f64) {
        if !(value.is_finite() && value >= lo && value <= hi) {
            self.fail(key, format!("must be in [{lo}, {hi}] (got {value})"));
        }
    }

    /// Every component finite.
    pub fn finite(&mut self, key: &str, values: &[f64]) {
        if let Some(bad) = values.iter().find(|v| !v.is_finite()) {
            self.fail(key, format!("must be finite (got {bad})"));
        }
    }

    /// Every component finite and > 0.
    pub fn all_positive(&mut self, key: &str, values: &[f64]) {
        if let Some(bad) = values.iter().find(|v| !(v.is_finite() && **v > 0.0)) {
            self.fail(
                key,
                format!("every component must be a finite number > 0 (got {bad})"),
            );
        }
    }

    /// `small` < `large`, reported at `small_key`.
    pub fn less_than(&mut self, small_key: &str, small: f64, large_key: &str, large: f64) {
        if !(small < large) {
            let large_key = self.key(large_key);
            self.fail(
                small_key,
                format!("must be < {large_key} = {large} (got {small})"),
            );
        }
    }

    /// Merges errors found elsewhere (already fully keyed).
    pub fn extend(&mut self, other: InvalidValues) {
        self.errors.extend(other.0);
    }

    /// Ok if nothing was recorded.
    pub fn finish(self) -> Result<(), InvalidValues> {
        if self.errors.is_empty() {
            Ok(())
        } else {
            Err(InvalidValues(self.errors))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_name_the_full_key_and_range() {
        let mut c = Checker::new();
        c.section("guidance", |g| {
            g.positive("k3", -1.0);
            g.less_than("r_m", 0.2, "r_t", 0.1);
            g.in_range("h_a", f64::NAN, 0.0, 1.0);
        });
        let err = c.finish().unwrap_err();
        let text = err.to_string();
        assert_eq!(err.0.len(), 3);
        assert!(
            text.contains("guidance.k3: must be a finite number > 0 (got -1)"),
            "{text}"
        );
        assert!(
            text.contains("guidance.r_m: must be < guidance.r_t = 0.1 (got 0.2)"),
            "{text}"
        );
        assert!(
            text.contains("guidance.h_a: must be in [0, 1] (got NaN)"),
            "{text}"
        );
    }

    #[test]
    fn valid_values_pass() {
        let mut c = Checker::new();
        c.positive("a", 1.0);
        c.non_negative("b", 0.0);
        c.all_positive("c", &[1.0, 2.0]);
        assert!(c.finish().is_ok());
    }
}
