//! The crate's errors: [`ShellError`] (contexts, nodes and their endpoints) and
//! [`ZenohError`] (Zenoh entities). A leaf module: everything else may use it.

use l04_msgs::cdr::CdrError;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum ShellError {
    #[error("ROS_DOMAIN_ID=`{0}` is not a domain id (0-232)")]
    DomainId(String),
    #[error("ROS_AUTOMATIC_DISCOVERY_RANGE=`{0}` is not LOCALHOST, SUBNET, OFF or SYSTEM_DEFAULT")]
    DiscoveryRange(String),
    #[error("RMW_IMPLEMENTATION=`{0}`: this build speaks DDS (unset, rmw_fastrtps_cpp, rmw_cyclonedds_cpp, rmw_connextdds) or Zenoh (rmw_zenoh_cpp)")]
    Rmw(String),
    #[error("Zenoh configuration: {0}")]
    Zenoh(String),
    #[error(transparent)]
    ZenohEntity(#[from] ZenohError),
    #[error("{what} needs DDS; RMW_IMPLEMENTATION=rmw_zenoh_cpp asks for Zenoh")]
    DdsOnly { what: String },
    #[error("`{name}` is not a valid ROS 2 name: {message}")]
    Name { name: String, message: String },
    #[error("DDS: {context}: {message}")]
    Dds { context: String, message: String },
    #[error("cannot install the signal handler: {0}")]
    Signal(std::io::Error),
    #[error("{topic}: this participant already {other} it; RustDDS neither delivers nor acknowledges within one participant (hand the data over in-process)")]
    OwnParticipant { topic: String, other: &'static str },
}

#[derive(Debug, Error)]
pub enum ZenohError {
    #[error("zenoh: {context}: {message}")]
    Zenoh { context: String, message: String },
    #[error("type hash of {type_name}: {message}")]
    TypeHash { type_name: String, message: String },
    #[error("{0}")]
    Cdr(#[from] CdrError),
    #[error("the attachment is not rmw_zenoh's (sequence number, timestamp, GID): {0} bytes")]
    Attachment(usize),
}
