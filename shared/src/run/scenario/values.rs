//! Scenario errors and the value checks every section's validation shares; each error
//! names the key and, where the file says, its line.

use crate::geometry::map::{MapError, Vec2};

use super::raw::RawPoint;

/// A scenario problem, naming where it is.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScenarioError {
    /// TOML syntax, a type mismatch or an unknown key (toml's message names the key and
    /// its line).
    #[error("{0}")]
    Parse(String),
    /// A value that parses but makes no sense.
    #[error("{key}{}: {message}", line.map(|l| format!(" (line {l})")).unwrap_or_default())]
    Invalid {
        key: String,
        line: Option<usize>,
        message: String,
    },
    /// The map cannot be built (its message is part of this one, not a separate cause).
    #[error("map: {0}")]
    Map(MapError),
}

impl From<MapError> for ScenarioError {
    fn from(e: MapError) -> Self {
        Self::Map(e)
    }
}

pub type Result<T> = std::result::Result<T, ScenarioError>;

pub fn invalid(
    key: impl Into<String>,
    line: Option<usize>,
    message: impl Into<String>,
) -> ScenarioError {
    ScenarioError::Invalid {
        key: key.into(),
        line,
        message: message.into(),
    }
}

/// The scenario text, for turning byte offsets into line numbers.
#[derive(Clone, Copy)]
pub struct Text<'a>(pub &'a str);

impl Text<'_> {
    /// The 1-based line of a byte offset.
    pub fn line(&self, offset: usize) -> usize {
        self.0
            .get(..offset)
            .map(|s| s.bytes().filter(|&b| b == b'\n').count() + 1)
            .unwrap_or(1)
    }

    /// The line where a spanned value starts.
    pub fn line_of<T>(&self, v: &toml::Spanned<T>) -> Option<usize> {
        Some(self.line(v.span().start))
    }
}

/// A required key of a section: `Some`, or an error naming it and the section's line.
pub fn required<T>(key: &str, section_line: Option<usize>, v: Option<T>) -> Result<T> {
    v.ok_or_else(|| invalid(key, section_line, "missing (this key is required)"))
}

pub fn positive(key: &str, v: f64) -> Result<f64> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(invalid(
            key,
            None,
            format!("must be a positive finite number, got {v}"),
        ))
    }
}

pub fn non_negative(key: &str, v: f64) -> Result<f64> {
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(invalid(
            key,
            None,
            format!("must be a finite number >= 0, got {v}"),
        ))
    }
}

pub fn probability(key: &str, v: f64) -> Result<f64> {
    if (0.0..=1.0).contains(&v) {
        Ok(v)
    } else {
        Err(invalid(
            key,
            None,
            format!("must be a probability in [0, 1], got {v}"),
        ))
    }
}

pub fn at_most(key: &str, v: f64, max: f64) -> Result<f64> {
    if v <= max {
        Ok(v)
    } else {
        Err(invalid(
            key,
            None,
            format!("must be at most {max}, got {v}"),
        ))
    }
}

/// One finite `[x, y]` pair.
pub fn point(key: &str, text: Text, raw: &RawPoint) -> Result<Vec2> {
    let (line, a) = (text.line_of(raw), raw.get_ref());
    if a.len() != 2 {
        return Err(invalid(
            key,
            line,
            format!("expected one [x, y] pair, got {} numbers {a:?}", a.len()),
        ));
    }
    if a.iter().all(|v| v.is_finite()) {
        Ok(Vec2::new(a[0], a[1]))
    } else {
        Err(invalid(
            key,
            line,
            format!("coordinates must be finite, got {a:?}"),
        ))
    }
}
