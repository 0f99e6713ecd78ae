//! The crate's errors: every variant names the file or topic it is about.

use std::path::PathBuf;

use l04_msgs::type_description::TypeHashError;

use crate::cdr::CdrError;

/// Why a message type's definition could not be assembled.
#[derive(Debug, thiserror::Error)]
pub enum DefinitionError {
    #[error("`{0}` is not a ROS 2 message type name (expected package/msg/Name)")]
    BadTypeName(String),
    #[error("no definition of `{type_name}` in the type catalog (needed by `{needed_by}`)")]
    NotFound { type_name: String, needed_by: String },
    #[error("`{0}` nests more than 50 levels deep (recursive definition?)")]
    TooDeep(String),
    #[error(transparent)]
    Hash(#[from] TypeHashError),
}

/// Everything that can go wrong writing, reading or repairing a bag.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: MCAP: {source}")]
    Mcap { path: PathBuf, source: mcap::McapError },
    #[error("{0}: the bag directory already exists (a bag is never overwritten)")]
    AlreadyExists(PathBuf),
    #[error("invalid writer options: {0}")]
    InvalidOptions(String),
    #[error("{path}: {reason}")]
    Metadata { path: PathBuf, reason: String },
    #[error("topic {topic}: {source}")]
    Definition { topic: String, source: DefinitionError },
    #[error("topic {topic}: {reason}")]
    InvalidTopic { topic: String, reason: String },
    #[error("topic {0} was already added to this bag")]
    DuplicateTopic(String),
    #[error("topic id {0} was not returned by this writer")]
    UnknownTopicId(usize),
    #[error("topic {topic}: CDR: {source}")]
    Cdr { topic: String, source: CdrError },
    #[error("{path}: channel {channel_id} is not in the file's summary")]
    UnknownChannel { path: PathBuf, channel_id: u16 },
    #[error("{0}: no summary section (the recording did not finish); `repair` restores it")]
    NoSummary(PathBuf),
    #[error("{0}: no .mcap files in the bag directory")]
    NoFiles(PathBuf),
    #[error("the writer failed earlier ({0}); the bag needs `repair`")]
    Failed(String),
}

pub type Result<T, E = BagError> = std::result::Result<T, E>;

/// Adds the path to an I/O or MCAP error.
pub(crate) trait Context<T> {
    fn at(self, path: &std::path::Path) -> Result<T>;
}

impl<T> Context<T> for std::result::Result<T, std::io::Error> {
    fn at(self, path: &std::path::Path) -> Result<T> {
        self.map_err(|source| BagError::Io { path: path.to_owned(), source })
    }
}

impl<T> Context<T> for std::result::Result<T, mcap::McapError> {
    fn at(self, path: &std::path::Path) -> Result<T> {
        self.map_err(|source| BagError::Mcap { path: path.to_owned(), source })
    }
}
