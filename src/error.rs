//! Error types of the library. Input errors name what the user wrote (the
//! parameter, and in sweep files the file, line and key); run failures are
//! not errors but a `status` on the run's row.

use std::fmt;
use std::path::PathBuf;

use crate::params::PARAM_SPECS;

/// A parameter name or value that cannot be used.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ParamError {
    /// The name is not a parameter of MODEL.md.
    #[error("unknown parameter '{name}'{}", suggestion_text(suggestion.as_deref()))]
    Unknown {
        /// The name given.
        name: String,
        /// The closest known name, when it looks like a typo.
        suggestion: Option<String>,
    },
    /// The value is outside the parameter's domain, or not a number.
    #[error("{name}: expected {expected}, got {found}")]
    Invalid {
        /// The parameter.
        name: String,
        /// What was given.
        found: String,
        /// What the parameter takes, with its unit.
        expected: String,
    },
}

impl ParamError {
    /// The parameter (or setting) the error is about.
    pub fn name(&self) -> &str {
        match self {
            ParamError::Unknown { name, .. } | ParamError::Invalid { name, .. } => name,
        }
    }
}

fn suggestion_text(suggestion: Option<&str>) -> String {
    match suggestion {
        Some(s) => format!(" (did you mean '{s}'?)"),
        None => {
            let names: Vec<&str> = PARAM_SPECS.iter().map(|s| s.name).collect();
            format!("; known parameters: {}", names.join(", "))
        }
    }
}

/// A problem in an input file, located by line and column.
#[derive(Clone, Debug, PartialEq)]
pub struct InputError {
    /// The file.
    pub path: PathBuf,
    /// 1-based line, 0 when the problem is the whole file.
    pub line: usize,
    /// 1-based column, 0 when unknown.
    pub column: usize,
    /// The key (dotted path) the problem is about; empty for syntax errors.
    pub key: String,
    /// What is wrong and what was expected.
    pub message: String,
}

impl fmt::Display for InputError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.path.display())?;
        if self.line > 0 {
            write!(f, ":{}", self.line)?;
            if self.column > 0 {
                write!(f, ":{}", self.column)?;
            }
        }
        f.write_str(": ")?;
        if !self.key.is_empty() && !self.message.starts_with(&self.key) {
            write!(f, "{}: ", self.key)?;
        }
        f.write_str(&self.message)
    }
}

impl std::error::Error for InputError {}

/// Every problem found in one input file.
#[derive(Clone, Debug, PartialEq)]
pub struct InputErrors(pub Vec<InputError>);

impl fmt::Display for InputErrors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, e) in self.0.iter().enumerate() {
            if i > 0 {
                f.write_str("\nerror: ")?;
            }
            write!(f, "{e}")?;
        }
        Ok(())
    }
}

impl std::error::Error for InputErrors {}
