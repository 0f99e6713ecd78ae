//! The middleware a node talks over, chosen the way ROS 2 chooses it: `RMW_IMPLEMENTATION`.
//! DDS (ros2-client's RustDDS) unless it says `rmw_zenoh_cpp`; then Zenoh ([`crate::rmw_zenoh`]).
//! The entity types here hide which one it is, so a node's code is the same for both.

use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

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
            let (key, value) = item.split_once('=').ok_or_else(|| ShellError::Zenoh(format!("ZENOH_CONFIG_OVERRIDE: `{item}` is not key=value")))?;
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

/// One endpoint's failures — samples that did not decode on a subscription, samples a
/// publisher could not send — counted for `/diagnostics` and logged at most once a second,
/// so a bad peer or a jammed transport shows without flooding the log, and nothing is lost
/// silently.
#[derive(Debug)]
pub struct EndpointErrors {
    topic: String,
    /// "decode" (a subscription) or "publish" (a publisher).
    kind: &'static str,
    count: AtomicU64,
    last_log: Mutex<Option<Instant>>,
}

/// The least time between two logs of one endpoint's errors.
const ERROR_LOG_PERIOD: Duration = Duration::from_secs(1);

impl EndpointErrors {
    pub fn new(topic: &str, kind: &'static str) -> Arc<Self> {
        Arc::new(Self { topic: topic.to_owned(), kind, count: AtomicU64::new(0), last_log: Mutex::new(None) })
    }

    pub fn topic(&self) -> &str {
        &self.topic
    }

    pub fn kind(&self) -> &'static str {
        self.kind
    }

    pub fn count(&self) -> u64 {
        self.count.load(Ordering::Relaxed)
    }

    fn record(&self, error: &dyn std::fmt::Display) {
        let count = self.count.fetch_add(1, Ordering::Relaxed) + 1;
        let mut last = self.last_log.lock().unwrap_or_else(|e| e.into_inner());
        if last.is_none_or(|t| t.elapsed() >= ERROR_LOG_PERIOD) {
            *last = Some(Instant::now());
            tracing::warn!(topic = %self.topic, count, "{} error: {error}", self.kind);
        }
    }
}

pub(crate) enum PublisherInner<M: RosMessage> {
    Dds(ros2_client::Publisher<M>),
    Zenoh(ZenohPublisher<M>),
}

/// A typed publisher on either middleware; every failed publish is counted and logged
/// ([`EndpointErrors`]).
pub struct Publisher<M: RosMessage> {
    pub(crate) inner: PublisherInner<M>,
    errors: Arc<EndpointErrors>,
}

impl<M: RosMessage> Publisher<M> {
    pub(crate) fn new(inner: PublisherInner<M>, topic: &str) -> Self {
        Self { inner, errors: EndpointErrors::new(topic, "publish") }
    }

    /// Sends `message`; a failure is counted and logged, and returned.
    pub fn publish(&self, message: M) -> Result<(), PublishError> {
        let sent = match &self.inner {
            PublisherInner::Dds(p) => p.publish(message).map_err(|e| PublishError::Dds(dds_error(e))),
            PublisherInner::Zenoh(p) => Ok(p.publish(&message)?),
        };
        if let Err(e) = &sent {
            self.errors.record(e);
        }
        sent
    }

    /// [`publish`](Self::publish) where nothing can be done about a failure but count it (the
    /// 1 kHz topics: the next sample replaces this one).
    pub fn send(&self, message: M) {
        let _counted = self.publish(message);
    }

    pub fn errors(&self) -> &Arc<EndpointErrors> {
        &self.errors
    }
}

pub(crate) enum SubscriptionInner<M: RosMessage> {
    Dds(ros2_client::Subscription<M>),
    Zenoh(ZenohSubscription<M>),
}

/// A typed subscription on either middleware; every sample that does not decode is counted
/// and logged ([`EndpointErrors`]).
pub struct Subscription<M: RosMessage> {
    pub(crate) inner: SubscriptionInner<M>,
    errors: Arc<EndpointErrors>,
}

/// A drain stops after this many failed samples in a row (a reader that only fails would
/// otherwise never return); the rest wait for the next one.
const MAX_ERRORS_PER_DRAIN: usize = 64;

impl<M: RosMessage + 'static> Subscription<M> {
    pub(crate) fn new(inner: SubscriptionInner<M>, topic: &str) -> Self {
        Self { inner, errors: EndpointErrors::new(topic, "decode") }
    }

    /// The oldest unread message, `None` when there is none; a sample that does not decode is
    /// counted and logged, and returned as the error.
    pub fn take(&self) -> Result<Option<M>, TakeError> {
        let taken = match &self.inner {
            SubscriptionInner::Dds(s) => s.take().map(|m| m.map(|(m, _)| m)).map_err(|e| TakeError::Dds(dds_error(e))),
            SubscriptionInner::Zenoh(s) => Ok(s.take()?),
        };
        if let Err(e) = &taken {
            self.errors.record(e);
        }
        taken
    }

    /// Every waiting message, oldest first: a sample that does not decode is counted, logged
    /// and skipped, and the drain goes on to the next one.
    pub fn messages(&self) -> Messages<'_, M> {
        Messages { subscription: self, errors_in_a_row: 0 }
    }

    pub fn errors(&self) -> &Arc<EndpointErrors> {
        &self.errors
    }
}

/// [`Subscription::messages`].
pub struct Messages<'a, M: RosMessage + 'static> {
    subscription: &'a Subscription<M>,
    errors_in_a_row: usize,
}

impl<M: RosMessage + 'static> Iterator for Messages<'_, M> {
    type Item = M;

    fn next(&mut self) -> Option<M> {
        while self.errors_in_a_row < MAX_ERRORS_PER_DRAIN {
            match self.subscription.take() {
                Ok(Some(m)) => {
                    self.errors_in_a_row = 0;
                    return Some(m);
                }
                Ok(None) => return None,
                Err(_) => self.errors_in_a_row += 1,
            }
        }
        None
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_endpoint_error_counts_and_the_log_is_rate_limited() {
        let e = EndpointErrors::new("/joint_states", "decode");
        for _ in 0..5 {
            e.record(&"bad CDR");
        }
        assert_eq!((e.count(), e.topic(), e.kind()), (5, "/joint_states", "decode"));
        // Logged once (the first), the next may log a second later.
        let logged = e.last_log.lock().unwrap().expect("logged");
        assert!(logged.elapsed() < ERROR_LOG_PERIOD);
    }
}
