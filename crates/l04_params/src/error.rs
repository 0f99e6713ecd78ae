use std::fmt;
use std::path::PathBuf;

use thiserror::Error;

/// One invalid value: the key (dotted, below `ros__parameters`) and what is wrong with it.
#[derive(Clone, Debug, PartialEq)]
pub struct Problem {
    pub key: String,
    pub problem: String,
}

impl Problem {
    pub fn new(key: impl Into<String>, problem: impl Into<String>) -> Self {
        Self { key: key.into(), problem: problem.into() }
    }
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "key `{}`: {}", self.key, self.problem)
    }
}

#[derive(Debug, Error)]
pub enum ParamsError {
    #[error("{}: cannot read: {source}", path.display())]
    Read { path: PathBuf, source: std::io::Error },
    /// YAML syntax, a missing or unknown key, or a value of the wrong type.
    #[error("{}: key `{key}`: {message}", path.display())]
    Parse { path: PathBuf, key: String, message: String },
    /// Well-formed but not a valid robot: every problem found, one per line.
    #[error("{}: {} invalid value(s):\n{}", path.display(), problems.len(), ProblemList(problems))]
    Invalid { path: PathBuf, problems: Vec<Problem> },
}

impl ParamsError {
    /// The keys this error is about (for tests and tools that point at the culprit).
    pub fn keys(&self) -> Vec<&str> {
        match self {
            ParamsError::Read { .. } => vec![],
            ParamsError::Parse { key, .. } => vec![key.as_str()],
            ParamsError::Invalid { problems, .. } => problems.iter().map(|p| p.key.as_str()).collect(),
        }
    }
}

struct ProblemList<'a>(&'a [Problem]);

impl fmt::Display for ProblemList<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, p) in self.0.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(f, "  - {p}")?;
        }
        Ok(())
    }
}

/// Collects problems while validating, so one run reports all of them.
#[derive(Default)]
pub struct Problems(pub Vec<Problem>);

impl Problems {
    pub fn push(&mut self, key: impl Into<String>, problem: impl Into<String>) {
        self.0.push(Problem::new(key, problem));
    }

    /// Adds a problem unless `ok`.
    pub fn require(&mut self, ok: bool, key: impl Into<String>, problem: impl Into<String>) {
        if !ok {
            self.push(key, problem);
        }
    }

    pub fn positive(&mut self, key: impl Into<String>, value: f64) {
        self.require(value.is_finite() && value > 0.0, key, format!("{value} must be finite and > 0"));
    }

    pub fn non_negative(&mut self, key: impl Into<String>, value: f64) {
        self.require(value.is_finite() && value >= 0.0, key, format!("{value} must be finite and >= 0"));
    }

    pub fn into_result(self, path: &std::path::Path) -> Result<(), ParamsError> {
        if self.0.is_empty() { Ok(()) } else { Err(ParamsError::Invalid { path: path.to_owned(), problems: self.0 }) }
    }
}
