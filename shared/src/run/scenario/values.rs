//! Scenario errors and the value checks every section's validation shares; each error
//! names the key and, where the file says, its line.

use crate::geometry::map::{MapError, Vec2};

use super::raw::{RawPoint, RawPos};
use crate::geometry::chart::Georef;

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

/// A position: `[x, y]` metres, or `{ lon, lat }` degrees on a chart's map (`geo`),
/// projected into the world frame; errors name the key and its line.
pub fn position(key: &str, text: Text, raw: &RawPoint, geo: Option<&Georef>) -> Result<Vec2> {
    let RawPos::LonLat { lon, lat } = *raw.get_ref() else {
        return point(key, text, raw);
    };
    let line = text.line_of(raw);
    let Some(geo) = geo else {
        return Err(invalid(
            key,
            line,
            "{ lon, lat } needs a map from a chart (`map.chart` with `map.bbox`); write [x, y] \
             in metres",
        ));
    };
    geo.to_world(lon, lat)
        .map_err(|e| invalid(key, line, e.to_string()))
}

/// A point in metres, one finite `[x, y]` pair; errors name the key and its line.
pub fn point(key: &str, text: Text, raw: &RawPoint) -> Result<Vec2> {
    let line = text.line_of(raw);
    let a = match raw.get_ref() {
        RawPos::Xy(a) => a,
        RawPos::LonLat { .. } => {
            return Err(invalid(
                key,
                line,
                "a deviation is metres in the formation's frame: write [x, y]",
            ))
        }
    };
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
