//! The thin runtime every node shares: a ROS 2 node on a loopback-only DDS participant (unless
//! the environment opens it) or on a Zenoh session (`RMW_IMPLEMENTATION=rmw_zenoh_cpp`), one
//! `mio` poll for every subscription and service, and SIGINT/SIGTERM turned into a clean stop.

use std::net::Ipv4Addr;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use l04_msgs::RosMessage;
use l04_msgs::std_srvs::{TriggerRequest, TriggerResponse};
use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::dds::rustdds::mio1::{Events, Interest, Poll, Token, Waker, event::Source};
use ros2_client::{MessageTypeName, Name, Node, NodeName, NodeOptions, QosProfile, ServiceMapping, ServiceTypeName};
use thiserror::Error;

use crate::middleware::{Client, Context, EndpointErrors, Middleware, Publisher, PublisherInner, Server, ServiceHalf, Subscription, SubscriptionInner};
use crate::rmw_zenoh::{ZenohContext, ZenohError, ZenohNode};

use crate::ParamUpdates;
use crate::args::RosArgs;
use crate::params::Declared;
use crate::qos;
use crate::topics::{self, Topic};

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

/// Which way an endpoint faces.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Direction {
    Publishes,
    Subscribes,
}

/// The DDS topics each participant of this process publishes and subscribes. RustDDS 0.15
/// never hands a sample to a reader of the writer's own participant, and the reader's missing
/// acknowledgements fill the writer's reliable window: after 8192 samples every write fails,
/// for every reader (the composed chain's pd reading gait/state stopped the walk at 204.8 s,
/// docs/log/2026-12-21.md). A second endpoint facing the other way is refused.
static DDS_TOPICS: std::sync::Mutex<Vec<(ros2_client::dds::rustdds::GUID, String, Direction)>> = std::sync::Mutex::new(Vec::new());

fn claim_dds_topic(context: &ros2_client::Context, topic: &Name, direction: Direction) -> Result<(), ShellError> {
    use ros2_client::dds::rustdds::RTPSEntity;
    let participant = context.domain_participant().guid();
    let topic = topic.to_string();
    let mut claimed = DDS_TOPICS.lock().unwrap_or_else(|e| e.into_inner());
    if claimed.iter().any(|(p, t, d)| *p == participant && *t == topic && *d != direction) {
        let other = match direction {
            Direction::Publishes => "subscribes",
            Direction::Subscribes => "publishes",
        };
        return Err(ShellError::OwnParticipant { topic, other });
    }
    claimed.push((participant, topic, direction));
    Ok(())
}

fn dds<E: std::fmt::Display>(context: impl Into<String>) -> impl FnOnce(E) -> ShellError {
    let context = context.into();
    move |e| ShellError::Dds { context, message: e.to_string() }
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
/// session of `$L04_PARAMS_DIR/zenoh.yaml` (see [`crate::middleware::zenoh_config`]).
pub fn open_context_in(domain: u16) -> Result<Context, ShellError> {
    match Middleware::from_env()? {
        Middleware::Zenoh => {
            let config = crate::middleware::zenoh_config(&l04_params::default_params_dir(), false)?;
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
    let builder = DomainParticipantBuilder::new(domain);
    let builder = if interfaces.is_empty() { builder } else { builder.with_only_networks(interfaces.iter().copied()) };
    let participant = builder.build().map_err(dds("creating the participant"))?;
    Ok(Context::Dds(ros2_client::Context::from_domain_participant(participant).map_err(dds("creating the context"))?))
}

/// The node on its middleware.
pub(crate) enum Backend {
    Dds { node: Node, context: ros2_client::Context },
    Zenoh(Arc<ZenohNode>),
}

/// A running node: publishers, subscriptions and services registered on one poll.
pub struct NodeShell {
    backend: Backend,
    /// Zenoh's arrivals come from its threads, not from a pollable source: they wake the poll.
    waker: Arc<Waker>,
    args: RosArgs,
    poll: Poll,
    events: Events,
    next_token: usize,
    stop: Arc<AtomicBool>,
    name: String,
    /// Every publisher's and subscription's error counter, for `/diagnostics`.
    endpoints: Endpoints,
}

/// The error counters of a node's endpoints (shared with its [`Diagnostics`](crate::Diagnostics)).
pub type Endpoints = Arc<std::sync::Mutex<Vec<Arc<EndpointErrors>>>>;

impl NodeShell {
    /// Opens the context and the node `default_name` (or `__node:=`), starts its spinner.
    pub fn new(default_name: &str, args: RosArgs) -> Result<Self, ShellError> {
        Self::with_context(open_context()?, default_name, args)
    }

    /// A node serving its parameters (`ros2 param`); sets of the tunable ones arrive on the
    /// returned [`ParamUpdates`].
    pub fn with_parameters(default_name: &str, args: RosArgs, declared: Declared) -> Result<(Self, ParamUpdates), ShellError> {
        Self::with_parameters_in(open_context()?, default_name, args, declared)
    }

    /// [`with_parameters`](Self::with_parameters) on an opened context (several nodes in one
    /// process share one participant, as ROS 2 composition does).
    pub fn with_parameters_in(context: Context, default_name: &str, args: RosArgs, declared: Declared) -> Result<(Self, ParamUpdates), ShellError> {
        let (values, validator, action, updates, started) = declared.into_hooks();
        if context.middleware() == Middleware::Zenoh {
            tracing::info!("on Zenoh the parameter services are not served: `ros2 param` does not reach this node (docs/zenoh.md)");
        }
        let mut options = NodeOptions::new().enable_rosout(true).parameter_validator(validator).parameter_set_action(action);
        for (name, value) in values {
            options = options.declare_parameter(&name, value);
        }
        let shell = Self::build(context, default_name, args, options)?;
        started.store(true, std::sync::atomic::Ordering::SeqCst);
        Ok((shell, updates))
    }

    /// A node on an already opened context.
    pub fn with_context(context: Context, default_name: &str, args: RosArgs) -> Result<Self, ShellError> {
        Self::build(context, default_name, args, NodeOptions::new().enable_rosout(true))
    }

    fn build(context: Context, default_name: &str, args: RosArgs, options: NodeOptions) -> Result<Self, ShellError> {
        let name = args.node_name.clone().unwrap_or_else(|| default_name.to_owned());
        let namespace = args.namespace.clone().unwrap_or_else(|| "/".to_owned());
        let node_name = NodeName::new(&namespace, &name).map_err(|e| ShellError::Name { name: format!("{namespace}/{name}"), message: format!("{e:?}") })?;
        let backend = match context {
            Context::Dds(context) => {
                let mut node =
                    context.new_node(node_name, options).map_err(|e| ShellError::Dds { context: "creating the node".into(), message: format!("{e:?}") })?;
                let spinner = node.spinner().map_err(dds("creating the spinner"))?;
                std::thread::Builder::new()
                    .name(format!("{name}-spin"))
                    .spawn(move || futures::executor::block_on(spinner.spin()))
                    .map_err(|e| ShellError::Dds { context: "spawning the spinner".into(), message: e.to_string() })?;
                Backend::Dds { node, context }
            }
            Context::Zenoh(context) => Backend::Zenoh(Arc::new(ZenohNode::new(context, &namespace, &name)?)),
        };
        let stop = Arc::new(AtomicBool::new(false));
        for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            signal_hook::flag::register(signal, Arc::clone(&stop)).map_err(ShellError::Signal)?;
        }
        let poll = Poll::new().map_err(|e| ShellError::Dds { context: "creating the poll".into(), message: e.to_string() })?;
        let waker =
            Waker::new(poll.registry(), Token(usize::MAX)).map_err(|e| ShellError::Dds { context: "creating the waker".into(), message: e.to_string() })?;
        Ok(Self { backend, waker: Arc::new(waker), args, poll, events: Events::with_capacity(64), next_token: 0, stop, name, endpoints: Endpoints::default() })
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    pub fn args(&self) -> &RosArgs {
        &self.args
    }

    pub(crate) fn backend(&self) -> &Backend {
        &self.backend
    }

    pub fn middleware(&self) -> Middleware {
        match self.backend {
            Backend::Dds { .. } => Middleware::Dds,
            Backend::Zenoh(_) => Middleware::Zenoh,
        }
    }

    /// Subscriptions matched with `publisher` (DDS) or on its topic in the graph (Zenoh).
    pub fn subscription_count<M: RosMessage>(&self, publisher: &Publisher<M>) -> usize {
        match (&self.backend, &publisher.inner) {
            (Backend::Dds { node, .. }, PublisherInner::Dds(p)) => p.get_subscription_count(node),
            (Backend::Zenoh(node), PublisherInner::Zenoh(p)) => node.context().subscription_count(p.name()),
            _ => 0,
        }
    }

    /// False once SIGINT or SIGTERM arrived.
    pub fn running(&self) -> bool {
        !self.stop.load(Ordering::Relaxed)
    }

    /// The fully qualified name: remapped, then a relative name put in the node's namespace
    /// (resolved here, not by ros2-client, which writes `rt//x` for `x` in the root namespace).
    fn name_of(&self, name: &str) -> Result<Name, ShellError> {
        let remapped = self.args.remap(name);
        let absolute = match (remapped.starts_with('/'), self.args.namespace.as_deref()) {
            (true, _) => remapped.to_owned(),
            (false, None) | (false, Some("/")) => format!("/{remapped}"),
            (false, Some(ns)) => format!("{}/{remapped}", ns.trim_end_matches('/')),
        };
        Name::parse(&absolute).map_err(|e| ShellError::Name { name: absolute.clone(), message: format!("{e:?}") })
    }

    fn register(&mut self, source: &mut impl Source, what: &str) -> Result<(), ShellError> {
        let token = Token(self.next_token);
        self.next_token += 1;
        self.poll
            .registry()
            .register(source, token, Interest::READABLE)
            .map_err(|e| ShellError::Dds { context: format!("polling {what}"), message: e.to_string() })
    }

    pub fn publisher<M: RosMessage>(&mut self, topic: &str, qos: QosProfile) -> Result<Publisher<M>, ShellError> {
        let name = self.name_of(topic)?;
        let inner = match &mut self.backend {
            Backend::Dds { node, context } => {
                claim_dds_topic(context, &name, Direction::Publishes)?;
                let t = node.create_topic(&name, MessageTypeName::new(M::PACKAGE, M::NAME), &qos).map_err(dds(format!("topic {topic}")))?;
                PublisherInner::Dds(node.create_publisher(&t, Some(qos)).map_err(dds("publisher"))?)
            }
            Backend::Zenoh(node) => PublisherInner::Zenoh(node.publisher(&name.to_string(), &qos)?),
        };
        let publisher = Publisher::new(inner, &name.to_string());
        self.endpoints.lock().unwrap_or_else(|e| e.into_inner()).push(Arc::clone(publisher.errors()));
        Ok(publisher)
    }

    /// A publisher on one of the suite's topics, with the QoS the table gives it.
    pub fn advertise<M: RosMessage>(&mut self, topic: &Topic<M>) -> Result<Publisher<M>, ShellError> {
        self.publisher(topic.name, topic.qos.profile())
    }

    /// A subscription to one of the suite's topics, with the QoS the table gives it.
    pub fn subscribe<M: RosMessage + 'static>(&mut self, topic: &Topic<M>) -> Result<Subscription<M>, ShellError> {
        self.subscription(topic.name, topic.qos.profile())
    }

    /// The node's `/diagnostics` status (`hardware_id`, e.g. `l04/pd`), which also reports
    /// every decode and publish error of this node's endpoints, per topic.
    pub fn diagnostics(&mut self, hardware_id: &str) -> Result<crate::Diagnostics, ShellError> {
        let publisher = self.advertise(&topics::DIAGNOSTICS)?;
        Ok(crate::Diagnostics::new(publisher, &self.name, hardware_id).with_endpoints(Arc::clone(&self.endpoints)))
    }

    /// A subscription whose arrivals wake [`NodeShell::wait`].
    pub fn subscription<M: RosMessage + 'static>(&mut self, topic: &str, qos: QosProfile) -> Result<Subscription<M>, ShellError> {
        let name = self.name_of(topic)?;
        let mut inner = match &mut self.backend {
            Backend::Dds { node, context } => {
                claim_dds_topic(context, &name, Direction::Subscribes)?;
                let t = node.create_topic(&name, MessageTypeName::new(M::PACKAGE, M::NAME), &qos).map_err(dds(format!("topic {topic}")))?;
                SubscriptionInner::Dds(node.create_subscription(&t, Some(qos)).map_err(dds("subscription"))?)
            }
            Backend::Zenoh(node) => SubscriptionInner::Zenoh(node.subscription(&name.to_string(), &qos, Arc::clone(&self.waker))?),
        };
        if let SubscriptionInner::Dds(s) = &mut inner {
            self.register(s, topic)?;
        }
        let subscription = Subscription::new(inner, &name.to_string());
        self.endpoints.lock().unwrap_or_else(|e| e.into_inner()).push(Arc::clone(subscription.errors()));
        Ok(subscription)
    }

    /// A service server (`pkg/srv/Type`) whose requests wake [`NodeShell::wait`].
    pub fn server<Req, Resp>(&mut self, service: &str, package: &str, type_name: &str) -> Result<Server<Req, Resp>, ShellError>
    where
        Req: ServiceHalf,
        Resp: ServiceHalf,
    {
        let name = self.name_of(service)?;
        let mut entity = match &mut self.backend {
            Backend::Dds { node, .. } => Server::Dds(
                node.create_server(ServiceMapping::Enhanced, &name, &ServiceTypeName::new(package, type_name), qos::services(), qos::services())
                    .map_err(dds(format!("service {service}")))?,
            ),
            Backend::Zenoh(node) => Server::Zenoh(node.server(&name.to_string(), package, type_name, Arc::clone(&self.waker))?),
        };
        if let Server::Dds(e) = &mut entity {
            self.register(e, service)?;
        }
        Ok(entity)
    }

    /// A service client (`pkg/srv/Type`) whose responses wake [`NodeShell::wait`].
    pub fn client<Req, Resp>(&mut self, service: &str, package: &str, type_name: &str) -> Result<Client<Req, Resp>, ShellError>
    where
        Req: ServiceHalf,
        Resp: ServiceHalf,
    {
        let name = self.name_of(service)?;
        let mut entity = match &mut self.backend {
            Backend::Dds { node, .. } => Client::Dds(
                node.create_client(ServiceMapping::Enhanced, &name, &ServiceTypeName::new(package, type_name), qos::services(), qos::services())
                    .map_err(dds(format!("client {service}")))?,
            ),
            Backend::Zenoh(node) => Client::Zenoh(node.client(&name.to_string(), package, type_name, Arc::clone(&self.waker))?),
        };
        if let Client::Dds(e) = &mut entity {
            self.register(e, service)?;
        }
        Ok(entity)
    }

    /// Calls a std_srvs/Trigger service, resending until it answers or `timeout` passes (a
    /// request sent before the service matched is lost). Only a response to one of this
    /// call's own requests counts: replies share a topic, and a reply to an earlier client
    /// (or an earlier resend) must not be taken for this call's. `Ok(None)`: no answer in time.
    pub fn call_trigger(&mut self, service: &str, timeout: Duration) -> Result<Option<TriggerResponse>, ShellError> {
        let client = self.client::<TriggerRequest, TriggerResponse>(service, "std_srvs", "Trigger")?;
        let deadline = std::time::Instant::now() + timeout;
        let mut sent = Vec::new();
        while std::time::Instant::now() < deadline && self.running() {
            match client.send_request(TriggerRequest::default()) {
                Ok(id) => sent.push(id),
                Err(_) => {
                    std::thread::sleep(Duration::from_millis(50));
                    continue;
                }
            }
            let round = std::time::Instant::now() + Duration::from_millis(300);
            while std::time::Instant::now() < round {
                self.wait(Duration::from_millis(20));
                while let Ok(Some((id, response))) = client.receive_response() {
                    if sent.contains(&id) {
                        return Ok(Some(response));
                    }
                }
            }
        }
        Ok(None)
    }

    /// Whether something arrived on this node's subscriptions or services since the last
    /// poll, without waiting: a caller that polls another node's shell (the composed chain)
    /// drains this one's only then, since an empty take allocates inside RustDDS. An
    /// interrupted poll counts as an arrival (draining for nothing is safe, missing is not).
    pub fn arrived(&mut self) -> bool {
        self.poll.poll(&mut self.events, Some(Duration::ZERO)).map_or(true, |()| !self.events.is_empty())
    }

    /// Sleeps until something arrives, a signal, or `timeout`. The caller then drains every
    /// subscription (the poll is edge-triggered).
    pub fn wait(&mut self, timeout: Duration) {
        // EINTR (a signal) is a normal wake-up: the caller checks `running()`.
        let _ = self.poll.poll(&mut self.events, Some(timeout));
    }
}

/// What the middleware crates may log unless `RUST_LOG` says otherwise: RustDDS logs every
/// full wake-up pipe at info and every reader it has no locator for yet at warn (~21 000
/// lines in a 20 s `sim.sh` run); their errors still show.
pub const QUIET_MIDDLEWARE: &str = "rustdds=error,ros2_client=warn,zenoh=warn";

/// The log filter of every node and tool: `level` (a node's `--log-level`) wins over
/// `RUST_LOG`; the default is `info` with the middleware crates quiet ([`QUIET_MIDDLEWARE`]).
pub fn log_filter(level: Option<&str>) -> tracing_subscriber::EnvFilter {
    use tracing_subscriber::EnvFilter;
    match level {
        Some(level) => EnvFilter::new(format!("{level},{QUIET_MIDDLEWARE}")),
        None => EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(format!("info,{QUIET_MIDDLEWARE}"))),
    }
}

/// Installs the `tracing` subscriber with [`log_filter`] of `--log-level`.
pub fn init_logging(args: &RosArgs) {
    let filter = log_filter(args.log_level.as_deref());
    let _ = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).try_init();
}

#[cfg(test)]
mod tests {
    use super::*;
    use l04_msgs::l04_msgs::GaitState;

    #[test]
    fn a_log_level_keeps_the_middleware_crates_quiet() {
        for level in ["debug", "warn"] {
            let directives = log_filter(Some(level)).to_string();
            assert!(directives.split(',').any(|d| d == level), "{directives}");
            for quiet in QUIET_MIDDLEWARE.split(',') {
                assert!(directives.split(',').any(|d| d == quiet), "{quiet} missing from {directives}");
            }
        }
    }

    fn dds_context() -> Context {
        open_dds_context_on(201, &[Ipv4Addr::LOCALHOST]).expect("a loopback participant")
    }

    #[test]
    fn a_participant_may_not_read_what_it_writes_on_dds() {
        let context = dds_context();
        let mut a = NodeShell::with_context(context.clone(), "a", RosArgs::default()).unwrap();
        let mut b = NodeShell::with_context(context, "b", RosArgs::default()).unwrap();
        let _writer = a.publisher::<GaitState>("gait/state", qos::control()).unwrap();
        // Another node of the same participant (as in the composed chain) may not read it ...
        let refused = b.subscription::<GaitState>("/gait/state", qos::control()).err().expect("refused");
        assert!(matches!(&refused, ShellError::OwnParticipant { topic, other: "publishes" } if topic == "/gait/state"), "{refused}");
        // ... but may read other topics and write this one too.
        b.subscription::<GaitState>("other", qos::control()).unwrap();
        b.publisher::<GaitState>("gait/state", qos::control()).unwrap();
        // Another participant of this process may read it, and then not write it.
        let mut c = NodeShell::with_context(dds_context(), "c", RosArgs::default()).unwrap();
        c.subscription::<GaitState>("gait/state", qos::control()).unwrap();
        let refused = c.publisher::<GaitState>("gait/state", qos::control()).err().expect("refused");
        assert!(matches!(&refused, ShellError::OwnParticipant { other: "subscribes", .. }), "{refused}");
    }
}
