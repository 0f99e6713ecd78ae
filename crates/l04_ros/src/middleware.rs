//! The middleware a node talks over, chosen the way ROS 2 chooses it: `RMW_IMPLEMENTATION`.
//! DDS (ros2-client's RustDDS) unless it says `rmw_zenoh_cpp`; then Zenoh ([`crate::rmw_zenoh`]).
//! The entity types here hide which one it is, so a node's code is the same for both.

use std::path::Path;
use std::sync::Arc;

use l04_msgs::RosMessage;
use l04_params::ZenohParams;
use ros2_client::service::RmwRequestId;

use crate::ShellError;
use crate::rmw_zenoh::{ZenohClient, ZenohContext, ZenohError, ZenohPublisher, ZenohServer, ZenohSubscription};

/// Which middleware: `RMW_IMPLEMENTATION` unset or a DDS one → DDS; `rmw_zenoh_cpp` → Zenoh.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Middleware {
    Dds,
    Zenoh,
}

pub const RMW_ZENOH: &str = "rmw_zenoh_cpp";

impl Middleware {
    pub fn from_env() -> Result<Self, ShellError> {
        match std::env::var("RMW_IMPLEMENTATION").as_deref() {
            Err(_) | Ok("") | Ok("rmw_fastrtps_cpp") | Ok("rmw_cyclonedds_cpp") | Ok("rmw_connextdds") => Ok(Self::Dds),
            Ok(RMW_ZENOH) => Ok(Self::Zenoh),
            Ok(other) => Err(ShellError::Rmw(other.to_owned())),
        }
    }
}

/// A ROS 2 context: one DDS participant or one Zenoh session per process, shared by its nodes.
#[derive(Clone)]
pub enum Context {
    Dds(ros2_client::Context),
    Zenoh(Arc<ZenohContext>),
}

impl Context {
    pub fn middleware(&self) -> Middleware {
        match self {
            Context::Dds(_) => Middleware::Dds,
            Context::Zenoh(_) => Middleware::Zenoh,
        }
    }

    /// The DDS context, for what only DDS has here (raw CDR endpoints, DDS discovery).
    pub fn dds(&self) -> Option<&ros2_client::Context> {
        match self {
            Context::Dds(context) => Some(context),
            Context::Zenoh(_) => None,
        }
    }
}

/// The Zenoh configuration of a node's session (`router: false`) or of the router: the
/// endpoints of `params/zenoh.yaml` (or the file `ZENOH_SESSION_CONFIG_URI` /
/// `ZENOH_ROUTER_CONFIG_URI` names), multicast scouting off, then `ZENOH_CONFIG_OVERRIDE`
/// (`key=value;key=value`), as rmw_zenoh reads them.
pub fn zenoh_config(params_dir: &Path, router: bool) -> Result<zenoh::Config, ShellError> {
    let bad = |what: String| move |e: Box<dyn std::error::Error + Send + Sync>| ShellError::Zenoh(format!("{what}: {e}"));
    let uri_var = if router { "ZENOH_ROUTER_CONFIG_URI" } else { "ZENOH_SESSION_CONFIG_URI" };
    let mut config = match std::env::var(uri_var) {
        Ok(uri) if !uri.is_empty() => zenoh::Config::from_file(&uri).map_err(bad(format!("{uri_var}={uri}")))?,
        _ => {
            let params = ZenohParams::load(params_dir).map_err(|e| ShellError::Zenoh(e.to_string()))?;
            let mut config = zenoh::Config::default();
            let json = |list: &[String]| serde_json::to_string(list).expect("strings serialize");
            let (mode, listen) = if router { ("router", &params.router.listen) } else { ("peer", &params.session.listen) };
            config.insert_json5("mode", &format!("\"{mode}\"")).map_err(bad("mode".into()))?;
            config.insert_json5("listen/endpoints", &json(listen)).map_err(bad("listen/endpoints".into()))?;
            if !router {
                config.insert_json5("connect/endpoints", &json(&params.session.connect)).map_err(bad("connect/endpoints".into()))?;
            }
            config
        }
    };
    // Never multicast: the robot's 1 kHz traffic stays where the endpoints say.
    config.insert_json5("scouting/multicast/enabled", "false").map_err(bad("scouting/multicast/enabled".into()))?;
    if let Ok(overrides) = std::env::var("ZENOH_CONFIG_OVERRIDE") {
        for item in overrides.split(';').map(str::trim).filter(|s| !s.is_empty()) {
            let (key, value) = item
                .split_once('=')
                .ok_or_else(|| ShellError::Zenoh(format!("ZENOH_CONFIG_OVERRIDE: `{item}` is not key=value")))?;
            config.insert_json5(key.trim(), value.trim()).map_err(bad(format!("ZENOH_CONFIG_OVERRIDE {key}")))?;
        }
    }
    Ok(config)
}

/// Why a publish failed (the sample is dropped; the caller counts or logs it).
#[derive(Debug, thiserror::Error)]
pub enum PublishError {
    #[error("DDS: {0}")]
    Dds(String),
    #[error(transparent)]
    Zenoh(#[from] ZenohError),
}

/// Why a take failed (the sample is gone; the next take goes on).
#[derive(Debug, thiserror::Error)]
pub enum TakeError {
    #[error("DDS: {0}")]
    Dds(String),
    #[error(transparent)]
    Zenoh(#[from] ZenohError),
}

fn dds_error(e: impl std::fmt::Display) -> String {
    e.to_string()
}

pub enum Publisher<M: RosMessage> {
    Dds(ros2_client::Publisher<M>),
    Zenoh(ZenohPublisher<M>),
}

impl<M: RosMessage> Publisher<M> {
    pub fn publish(&self, message: M) -> Result<(), PublishError> {
        match self {
            Publisher::Dds(p) => p.publish(message).map_err(|e| PublishError::Dds(dds_error(e))),
            Publisher::Zenoh(p) => Ok(p.publish(&message)?),
        }
    }
}

pub enum Subscription<M: RosMessage> {
    Dds(ros2_client::Subscription<M>),
    Zenoh(ZenohSubscription<M>),
}

impl<M: RosMessage + 'static> Subscription<M> {
    /// The oldest unread message, `None` when there is none.
    pub fn take(&self) -> Result<Option<M>, TakeError> {
        match self {
            Subscription::Dds(s) => s.take().map(|m| m.map(|(m, _)| m)).map_err(|e| TakeError::Dds(dds_error(e))),
            Subscription::Zenoh(s) => Ok(s.take()?),
        }
    }
}

/// A service's request or response type, as both middlewares carry it.
pub trait ServiceHalf: RosMessage + ros2_client::Message + Clone + 'static {}
impl<T: RosMessage + ros2_client::Message + Clone + 'static> ServiceHalf for T {}

/// Names one received request, for its answer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RequestId {
    Dds(RmwRequestId),
    Zenoh(i64),
}

pub enum Server<Req: ros2_client::Message, Resp: ros2_client::Message> {
    Dds(ros2_client::Server<Req, Resp>),
    Zenoh(ZenohServer<Req, Resp>),
}

impl<Req, Resp> Server<Req, Resp>
where
    Req: ServiceHalf,
    Resp: ServiceHalf,
{
    pub fn receive_request(&self) -> Result<Option<(RequestId, Req)>, TakeError> {
        match self {
            Server::Dds(s) => s.receive_request().map(|r| r.map(|(id, req)| (RequestId::Dds(id), req))).map_err(|e| TakeError::Dds(dds_error(e))),
            Server::Zenoh(s) => Ok(s.receive_request()?.map(|(id, req)| (RequestId::Zenoh(id), req))),
        }
    }

    pub fn send_response(&self, id: RequestId, response: Resp) -> Result<(), PublishError> {
        match (self, id) {
            (Server::Dds(s), RequestId::Dds(id)) => s.send_response(id, response).map_err(|e| PublishError::Dds(dds_error(e))),
            (Server::Zenoh(s), RequestId::Zenoh(id)) => Ok(s.send_response(id, &response)?),
            _ => Err(PublishError::Dds("the request id is from the other middleware".into())),
        }
    }
}

pub enum Client<Req: ros2_client::Message, Resp: ros2_client::Message> {
    Dds(ros2_client::Client<Req, Resp>),
    Zenoh(ZenohClient<Req, Resp>),
}

impl<Req, Resp> Client<Req, Resp>
where
    Req: ServiceHalf,
    Resp: ServiceHalf,
{
    pub fn send_request(&self, request: Req) -> Result<RequestId, PublishError> {
        match self {
            Client::Dds(c) => c.send_request(request).map(RequestId::Dds).map_err(|e| PublishError::Dds(dds_error(e))),
            Client::Zenoh(c) => Ok(RequestId::Zenoh(c.send_request(&request)?)),
        }
    }

    pub fn receive_response(&self) -> Result<Option<(RequestId, Resp)>, TakeError> {
        match self {
            Client::Dds(c) => c.receive_response().map(|r| r.map(|(id, resp)| (RequestId::Dds(id), resp))).map_err(|e| TakeError::Dds(dds_error(e))),
            Client::Zenoh(c) => Ok(c.receive_response()?.map(|(id, resp)| (RequestId::Zenoh(id), resp))),
        }
    }
}

/// Opens a Zenoh router (`l04 router`): `params/zenoh.yaml`'s `router.listen`, or `listen`
/// when given. It routes discovery and, for peers that cannot reach each other directly
/// (a laptop on Wi-Fi), the data. Dropping the session stops it.
pub fn open_router(params_dir: &Path, listen: &[String]) -> Result<zenoh::Session, ShellError> {
    use zenoh::Wait;
    let mut config = zenoh_config(params_dir, true)?;
    if !listen.is_empty() {
        let endpoints = serde_json::to_string(listen).expect("strings serialize");
        config.insert_json5("listen/endpoints", &endpoints).map_err(|e| ShellError::Zenoh(format!("--listen {endpoints}: {e}")))?;
    }
    zenoh::open(config).wait().map_err(|e| ShellError::Zenoh(format!("opening the router: {e}")))
}
