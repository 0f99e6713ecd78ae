//! The middleware a node talks over, chosen the way ROS 2 chooses it: `RMW_IMPLEMENTATION`.
//! DDS (ros2-client's RustDDS, [`dds`]) unless it says `rmw_zenoh_cpp`; then Zenoh
//! ([`rmw_zenoh`]). This module is the one place that picks ([`open_context_in`]) and the
//! one that knows there are two: [`Node`] creates entities on either, and the entity types
//! ([`Publisher`], [`Subscription`], [`Server`], [`Client`], [`raw`]'s byte endpoints) hide
//! which one it is, so a node's code is the same for both.

use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use l04_msgs::RosMessage;
use l04_params::ZenohParams;
use ros2_client::service::RmwRequestId;

pub mod dds;
pub mod raw;
pub mod rmw_zenoh;

use std::net::Ipv4Addr;

use ros2_client::dds::rustdds::mio1::{Interest, Registry, Token, Waker};
use ros2_client::{Name, NodeName, NodeOptions, QosProfile};

pub use self::dds::ServiceHalf;
use self::dds::{DdsNode, dds};
use self::rmw_zenoh::{ZenohClient, ZenohContext, ZenohNode, ZenohPublisher, ZenohServer, ZenohSubscription};
use crate::error::{ShellError, ZenohError};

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

/// Who may discover this participant, as ROS 2's `ROS_AUTOMATIC_DISCOVERY_RANGE` says.
/// Unset means LOCALHOST here (ROS 2's default is SUBNET): the 1 kHz topics must not leave
/// the robot unless the operator asks for it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DiscoveryRange {
    Localhost,
    Subnet,
}

impl DiscoveryRange {
    pub fn from_env() -> Result<Self, ShellError> {
        match std::env::var("ROS_AUTOMATIC_DISCOVERY_RANGE").as_deref() {
            Err(_) | Ok("") | Ok("LOCALHOST") | Ok("OFF") => Ok(Self::Localhost),
            Ok("SUBNET") | Ok("SYSTEM_DEFAULT") => Ok(Self::Subnet),
            Ok(other) => Err(ShellError::DiscoveryRange(other.to_owned())),
        }
    }
}

/// `ROS_DOMAIN_ID`, default 0.
pub fn domain_id_from_env() -> Result<u16, ShellError> {
    match std::env::var("ROS_DOMAIN_ID") {
        Err(_) => Ok(0),
        Ok(s) if s.is_empty() => Ok(0),
        Ok(s) => s.parse::<u16>().ok().filter(|d| *d <= 232).ok_or(ShellError::DomainId(s)),
    }
}

/// A ROS 2 context on the middleware, domain and discovery range the environment asks for.
pub fn open_context() -> Result<Context, ShellError> {
    open_context_in(domain_id_from_env()?)
}

/// A ROS 2 context on `domain` (tests give each run its own domain): DDS, or Zenoh with the
/// session of `$L04_PARAMS_DIR/zenoh.yaml` (see [`zenoh_config`]).
pub fn open_context_in(domain: u16) -> Result<Context, ShellError> {
    match Middleware::from_env()? {
        Middleware::Zenoh => {
            let config = zenoh_config(&l04_params::default_params_dir(), ZenohRole::Session)?;
            Ok(Context::Zenoh(ZenohContext::open(domain, config)?))
        }
        Middleware::Dds => match DiscoveryRange::from_env()? {
            DiscoveryRange::Localhost => open_dds_context_on(domain, &[Ipv4Addr::LOCALHOST]),
            DiscoveryRange::Subnet => open_dds_context_on(domain, &[]),
        },
    }
}

/// A DDS context on `domain` reachable on the interfaces with these addresses only (empty:
/// every interface), whatever `RMW_IMPLEMENTATION` says. The remote gateway's network side.
pub fn open_dds_context_on(domain: u16, interfaces: &[Ipv4Addr]) -> Result<Context, ShellError> {
    Ok(Context::Dds(dds::participant_context(domain, interfaces)?))
}

/// A value as zenoh's json5 configuration takes it.
fn json<T: serde::Serialize + ?Sized>(value: &T) -> String {
    serde_json::to_string(value).expect("strings, paths and flags serialize")
}

/// Which Zenoh configuration [`zenoh_config`] builds.
#[derive(Clone, Copy, Debug)]
pub enum ZenohRole<'a> {
    /// A node's session (peer mode).
    Session,
    /// The router, on `listen` instead of zenoh.yaml's `router.listen` unless empty.
    Router { listen: &'a [String] },
}

/// The Zenoh configuration of a node's session or of the router: the endpoints of
/// `params/zenoh.yaml` (or the file `ZENOH_SESSION_CONFIG_URI` / `ZENOH_ROUTER_CONFIG_URI`
/// names), the router's LAN door (access rules, mutual TLS), multicast scouting off, then
/// `ZENOH_CONFIG_OVERRIDE` (`key=value;key=value`), as rmw_zenoh reads them.
pub fn zenoh_config(params_dir: &Path, role: ZenohRole) -> Result<zenoh::Config, ShellError> {
    let bad = |what: String| move |e: Box<dyn std::error::Error + Send + Sync>| ShellError::Zenoh(format!("{what}: {e}"));
    let uri_var = if matches!(role, ZenohRole::Router { .. }) { "ZENOH_ROUTER_CONFIG_URI" } else { "ZENOH_SESSION_CONFIG_URI" };
    let mut config = match std::env::var(uri_var) {
        Ok(uri) if !uri.is_empty() => {
            let mut config = zenoh::Config::from_file(&uri).map_err(bad(format!("{uri_var}={uri}")))?;
            if let ZenohRole::Router { listen } = role
                && !listen.is_empty()
            {
                config.insert_json5("listen/endpoints", &json(listen)).map_err(bad("--listen".into()))?;
            }
            config
        }
        _ => {
            let listen_override = match role {
                ZenohRole::Router { listen } => listen,
                ZenohRole::Session => &[],
            };
            let params = ZenohParams::load_with_router_listen(params_dir, listen_override).map_err(|e| ShellError::Zenoh(e.to_string()))?;
            let mut config = zenoh::Config::default();
            let mut set = |key: &str, value: String| config.insert_json5(key, &value).map_err(bad(key.into()));
            match role {
                ZenohRole::Session => {
                    set("mode", json(&"peer"))?;
                    set("listen/endpoints", json(&params.session.listen))?;
                    set("connect/endpoints", json(&params.session.connect))?;
                }
                ZenohRole::Router { .. } => {
                    set("mode", json(&"router"))?;
                    set("listen/endpoints", json(&params.router.listen))?;
                    if let Some(tls) = &params.router.lan.tls {
                        // Mutual: a laptop shows a certificate the robot's CA signed. Applies to tls/ links only.
                        set("transport/link/tls/root_ca_certificate", json(&tls.root_ca))?;
                        set("transport/link/tls/listen_certificate", json(&tls.certificate))?;
                        set("transport/link/tls/listen_private_key", json(&tls.private_key))?;
                        set("transport/link/tls/enable_mtls", json(&true))?;
                        set("transport/link/tls/close_link_on_expiration", json(&true))?;
                    }
                    if let Some(acl) = lan_access_control(&params.router.lan) {
                        tracing::info!(interfaces = ?params.router.lan.interfaces, tls = params.router.lan.tls.is_some(), "the router's LAN door: /cmd_vel in, the mode services, the graph and low-rate telemetry; everything else denied");
                        set("access_control", acl.to_string())?;
                    }
                }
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

/// zenoh's `access_control` for zenoh.yaml's `router.lan` (None without interfaces): loopback
/// may do anything; the LAN interfaces what the DDS gateway offers the network (docs/network.md),
/// but for the 1 kHz joint states and IMU (the gateway decimates them; Zenoh cannot).
/// Keys are rmw_zenoh's, `<domain>/<name>/<type>/<hash>`.
pub fn lan_access_control(lan: &l04_params::LanAccess) -> Option<serde_json::Value> {
    if lan.interfaces.is_empty() {
        return None;
    }
    let keys = |names: &[&str]| names.iter().map(|n| format!("*/{n}/**")).collect::<Vec<_>>();
    let mut services = vec!["l04/damp", "l04/estop"];
    services.extend(lan.allow_stand.then_some("l04/stand"));
    services.extend(lan.allow_walk.then_some("l04/walk"));
    let telemetry = ["l04/mode", "diagnostics", "gait/state"];
    let rule = |id: &str, messages: &[&str], flows: &[&str], key_exprs: Vec<String>| serde_json::json!({"id": id, "messages": messages, "flows": flows, "permission": "allow", "key_exprs": key_exprs});
    let every =
        ["put", "delete", "declare_subscriber", "query", "reply", "declare_queryable", "liveliness_token", "liveliness_query", "declare_liveliness_subscriber"];
    Some(serde_json::json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": [
            rule("loopback", &every, &["ingress", "egress"], vec!["**".into()]),
            rule("lan_cmd_vel", &["put"], &["ingress"], keys(&["cmd_vel"])),
            rule("lan_calls", &["query"], &["ingress"], keys(&services)),
            rule("lan_answers", &["reply"], &["egress"], keys(&services)),
            rule("lan_graph", &["liveliness_token", "liveliness_query", "declare_liveliness_subscriber"], &["ingress", "egress"], vec!["@ros2_lv/**".into()]),
            rule("lan_telemetry_asked", &["declare_subscriber", "query"], &["ingress"], keys(&telemetry)),
            rule("lan_telemetry", &["put", "reply"], &["egress"], keys(&telemetry)),
        ],
        "subjects": [{"id": "loopback", "interfaces": ["lo"]}, lan_subject(lan)],
        "policies": [
            {"rules": ["loopback"], "subjects": ["loopback"]},
            {"rules": ["lan_cmd_vel", "lan_calls", "lan_answers", "lan_graph", "lan_telemetry_asked", "lan_telemetry"], "subjects": ["lan"]},
        ],
    }))
}

/// Who the LAN rules are for: sessions over the LAN interfaces; with mutual TLS only over TLS
/// links and, if named, only the clients whose certificate carries one of the common names.
fn lan_subject(lan: &l04_params::LanAccess) -> serde_json::Value {
    let mut subject = serde_json::json!({"id": "lan", "interfaces": lan.interfaces});
    if let Some(tls) = &lan.tls {
        subject["link_protocols"] = serde_json::json!(["tls"]);
        if !tls.clients.is_empty() {
            subject["cert_common_names"] = serde_json::json!(tls.clients);
        }
    }
    subject
}

/// The error counters of a node's endpoints (shared with its [`Diagnostics`](crate::Diagnostics)).
pub type Endpoints = Arc<Mutex<Vec<Arc<EndpointErrors>>>>;

/// How an entity's arrivals wake its node's poll: a DDS entity is a mio source registered
/// with `registry` as `token`; Zenoh's arrivals come from its threads and wake `waker`.
pub struct Wake<'a> {
    pub registry: &'a Registry,
    pub token: Token,
    pub waker: &'a Arc<Waker>,
}

/// A ROS 2 node on its middleware; every entity is created here.
pub enum Node {
    Dds(DdsNode),
    Zenoh(Arc<ZenohNode>),
}

impl Node {
    /// The node `namespace`/`name` on `context`; `options` (parameters, rosout) apply on DDS.
    pub fn new(context: Context, namespace: &str, name: &str, options: NodeOptions) -> Result<Self, ShellError> {
        // Checked for both middlewares: on Zenoh the names go into liveliness keys.
        let node_name = NodeName::new(namespace, name).map_err(|e| ShellError::Name { name: format!("{namespace}/{name}"), message: format!("{e:?}") })?;
        match context {
            Context::Dds(context) => Ok(Node::Dds(DdsNode::new(context, node_name, options)?)),
            Context::Zenoh(context) => Ok(Node::Zenoh(Arc::new(ZenohNode::new(context, namespace, name)?))),
        }
    }

    pub fn middleware(&self) -> Middleware {
        match self {
            Node::Dds(_) => Middleware::Dds,
            Node::Zenoh(_) => Middleware::Zenoh,
        }
    }

    pub fn publisher<M: RosMessage>(&mut self, name: &Name, qos: QosProfile) -> Result<Publisher<M>, ShellError> {
        let inner = match self {
            Node::Dds(node) => PublisherInner::Dds(node.publisher(name, qos)?),
            Node::Zenoh(node) => PublisherInner::Zenoh(node.publisher(&name.to_string(), &qos)?),
        };
        Ok(Publisher::new(inner, &name.to_string()))
    }

    pub fn subscription<M: RosMessage + 'static>(&mut self, name: &Name, qos: QosProfile, wake: Wake) -> Result<Subscription<M>, ShellError> {
        let inner = match self {
            Node::Dds(node) => {
                let mut s = node.subscription(name, qos)?;
                register(&wake, &mut s, name)?;
                SubscriptionInner::Dds(s)
            }
            Node::Zenoh(node) => SubscriptionInner::Zenoh(node.subscription(&name.to_string(), &qos, Arc::clone(wake.waker))?),
        };
        Ok(Subscription::new(inner, &name.to_string()))
    }

    pub fn server<Req: ServiceHalf, Resp: ServiceHalf>(
        &mut self,
        name: &Name,
        package: &str,
        type_name: &str,
        wake: Wake,
    ) -> Result<Server<Req, Resp>, ShellError> {
        match self {
            Node::Dds(node) => {
                let mut s = node.server(name, package, type_name)?;
                register(&wake, &mut s, name)?;
                Ok(Server::Dds(s))
            }
            Node::Zenoh(node) => Ok(Server::Zenoh(node.server(&name.to_string(), package, type_name, Arc::clone(wake.waker))?)),
        }
    }

    pub fn client<Req: ServiceHalf, Resp: ServiceHalf>(
        &mut self,
        name: &Name,
        package: &str,
        type_name: &str,
        wake: Wake,
    ) -> Result<Client<Req, Resp>, ShellError> {
        match self {
            Node::Dds(node) => {
                let mut c = node.client(name, package, type_name)?;
                register(&wake, &mut c, name)?;
                Ok(Client::Dds(c))
            }
            Node::Zenoh(node) => Ok(Client::Zenoh(node.client(&name.to_string(), package, type_name, Arc::clone(wake.waker))?)),
        }
    }

    /// Subscriptions matched with `publisher` (DDS) or on its topic in the graph (Zenoh).
    pub fn subscription_count<M: RosMessage>(&self, publisher: &Publisher<M>) -> usize {
        match (self, &publisher.inner) {
            (Node::Dds(node), PublisherInner::Dds(p)) => node.subscription_count(p),
            (Node::Zenoh(node), PublisherInner::Zenoh(p)) => node.context().subscription_count(p.name()),
            _ => 0,
        }
    }

    /// Publishers discovered on the fully qualified topic `name` (DDS: SEDP's writers; Zenoh:
    /// the graph's liveliness tokens).
    pub fn publisher_count(&self, name: &Name) -> usize {
        match self {
            Node::Dds(node) => node.publisher_count(name),
            Node::Zenoh(node) => node.context().publisher_count(&name.to_string()),
        }
    }
}

fn register(wake: &Wake, source: &mut impl ros2_client::dds::rustdds::mio1::event::Source, name: &Name) -> Result<(), ShellError> {
    wake.registry.register(source, wake.token, Interest::READABLE).map_err(dds(format!("polling {name}")))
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

enum PublisherInner<M: RosMessage> {
    Dds(ros2_client::Publisher<M>),
    Zenoh(ZenohPublisher<M>),
}

/// A typed publisher on either middleware; every failed publish is counted and logged
/// ([`EndpointErrors`]).
pub struct Publisher<M: RosMessage> {
    inner: PublisherInner<M>,
    errors: Arc<EndpointErrors>,
}

impl<M: RosMessage> Publisher<M> {
    fn new(inner: PublisherInner<M>, topic: &str) -> Self {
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

enum SubscriptionInner<M: RosMessage> {
    Dds(ros2_client::Subscription<M>),
    Zenoh(ZenohSubscription<M>),
}

/// A typed subscription on either middleware; every sample that does not decode is counted
/// and logged ([`EndpointErrors`]).
pub struct Subscription<M: RosMessage> {
    inner: SubscriptionInner<M>,
    errors: Arc<EndpointErrors>,
}

/// A drain stops after this many failed samples in a row (a reader that only fails would
/// otherwise never return); the rest wait for the next one.
const MAX_ERRORS_PER_DRAIN: usize = 64;

impl<M: RosMessage + 'static> Subscription<M> {
    fn new(inner: SubscriptionInner<M>, topic: &str) -> Self {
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
    let config = zenoh_config(params_dir, ZenohRole::Router { listen })?;
    zenoh::open(config).wait().map_err(|e| ShellError::Zenoh(format!("opening the router: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_lan_door_offers_stand_and_walk_only_when_allowed() {
        let mut lan = l04_params::LanAccess::default();
        assert!(lan_access_control(&lan).is_none(), "no interfaces: no access control");
        lan.interfaces = vec!["wlan0".into()];
        let calls = |lan: &l04_params::LanAccess| {
            lan_access_control(lan).unwrap()["rules"].as_array().unwrap().iter().find(|r| r["id"] == "lan_calls").unwrap()["key_exprs"].clone()
        };
        assert_eq!(calls(&lan), serde_json::json!(["*/l04/damp/**", "*/l04/estop/**"]));
        lan.allow_walk = true;
        assert_eq!(calls(&lan), serde_json::json!(["*/l04/damp/**", "*/l04/estop/**", "*/l04/walk/**"]));
        let acl = lan_access_control(&lan).unwrap();
        assert_eq!((acl["default_permission"].as_str(), acl["subjects"][1]["interfaces"].clone()), (Some("deny"), serde_json::json!(["wlan0"])));
    }

    #[test]
    fn with_tls_the_lan_rules_are_for_tls_links_and_the_named_clients() {
        let mut lan = l04_params::LanAccess { interfaces: vec!["wlan0".into()], ..Default::default() };
        assert!(lan_subject(&lan).get("link_protocols").is_none(), "plain TCP door: any link");
        let files = |name: &str| std::path::PathBuf::from(format!("/robot/{name}.pem"));
        let tls = l04_params::LanTls { root_ca: files("ca"), certificate: files("router"), private_key: files("router.key"), clients: vec![] };
        lan.tls = Some(tls.clone());
        let subject = lan_subject(&lan);
        assert_eq!((subject["link_protocols"].clone(), subject.get("cert_common_names")), (serde_json::json!(["tls"]), None));
        lan.tls = Some(l04_params::LanTls { clients: vec!["operator".into()], ..tls });
        assert_eq!(lan_access_control(&lan).unwrap()["subjects"][1]["cert_common_names"], serde_json::json!(["operator"]));
    }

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
