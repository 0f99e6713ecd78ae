//! The thin runtime every node shares: a ROS 2 node on a loopback-only DDS participant (unless
//! the environment opens it), its spinner thread, one `mio` poll for every subscription and
//! service, and SIGINT/SIGTERM turned into a clean stop.

use std::net::Ipv4Addr;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use l04_msgs::RosMessage;
use l04_msgs::std_srvs::{TriggerRequest, TriggerResponse};
use ros2_client::dds::rustdds::mio1::{Events, Interest, Poll, Token, event::Source};
use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::{
    Context, MessageTypeName, Name, Node, NodeName, NodeOptions, Publisher, QosProfile, Server, ServiceMapping,
    ServiceTypeName, Subscription,
};
use thiserror::Error;

use crate::args::RosArgs;
use crate::params::Declared;
use crate::ParamUpdates;
use crate::qos;

#[derive(Debug, Error)]
pub enum ShellError {
    #[error("ROS_DOMAIN_ID=`{0}` is not a domain id (0-232)")]
    DomainId(String),
    #[error("ROS_AUTOMATIC_DISCOVERY_RANGE=`{0}` is not LOCALHOST, SUBNET, OFF or SYSTEM_DEFAULT")]
    DiscoveryRange(String),
    #[error("RMW_IMPLEMENTATION=`{0}`: this build speaks DDS only (rmw_fastrtps_cpp, rmw_cyclonedds_cpp); Zenoh lands with the recording issue")]
    Rmw(String),
    #[error("`{name}` is not a valid ROS 2 name: {message}")]
    Name { name: String, message: String },
    #[error("DDS: {context}: {message}")]
    Dds { context: String, message: String },
    #[error("cannot install the signal handler: {0}")]
    Signal(std::io::Error),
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

fn check_rmw() -> Result<(), ShellError> {
    match std::env::var("RMW_IMPLEMENTATION").as_deref() {
        Err(_) | Ok("") | Ok("rmw_fastrtps_cpp") | Ok("rmw_cyclonedds_cpp") | Ok("rmw_connextdds") => Ok(()),
        Ok(other) => Err(ShellError::Rmw(other.to_owned())),
    }
}

/// A ROS 2 context on the domain and discovery range the environment asks for.
pub fn open_context() -> Result<Context, ShellError> {
    open_context_in(domain_id_from_env()?)
}

/// A ROS 2 context on `domain` (tests give each run its own domain).
pub fn open_context_in(domain: u16) -> Result<Context, ShellError> {
    match DiscoveryRange::from_env()? {
        DiscoveryRange::Localhost => open_context_on(domain, &[Ipv4Addr::LOCALHOST]),
        DiscoveryRange::Subnet => open_context_on(domain, &[]),
    }
}

/// A ROS 2 context on `domain` reachable on the interfaces with these addresses only
/// (empty: every interface). The remote gateway's network side uses it.
pub fn open_context_on(domain: u16, interfaces: &[Ipv4Addr]) -> Result<Context, ShellError> {
    check_rmw()?;
    let builder = DomainParticipantBuilder::new(domain);
    let builder = if interfaces.is_empty() { builder } else { builder.with_only_networks(interfaces.iter().copied()) };
    let participant = builder.build().map_err(dds("creating the participant"))?;
    Context::from_domain_participant(participant).map_err(dds("creating the context"))
}

/// A running node: publishers, subscriptions and services registered on one poll.
pub struct NodeShell {
    node: Node,
    args: RosArgs,
    poll: Poll,
    events: Events,
    next_token: usize,
    stop: Arc<AtomicBool>,
    name: String,
}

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
        let node_name = NodeName::new(&namespace, &name)
            .map_err(|e| ShellError::Name { name: format!("{namespace}/{name}"), message: format!("{e:?}") })?;
        let mut node = context
            .new_node(node_name, options)
            .map_err(|e| ShellError::Dds { context: "creating the node".into(), message: format!("{e:?}") })?;
        let spinner = node.spinner().map_err(dds("creating the spinner"))?;
        std::thread::Builder::new()
            .name(format!("{name}-spin"))
            .spawn(move || futures::executor::block_on(spinner.spin()))
            .map_err(|e| ShellError::Dds { context: "spawning the spinner".into(), message: e.to_string() })?;
        let stop = Arc::new(AtomicBool::new(false));
        for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            signal_hook::flag::register(signal, Arc::clone(&stop)).map_err(ShellError::Signal)?;
        }
        let poll = Poll::new().map_err(|e| ShellError::Dds { context: "creating the poll".into(), message: e.to_string() })?;
        Ok(Self { node, args, poll, events: Events::with_capacity(64), next_token: 0, stop, name })
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    pub fn args(&self) -> &RosArgs {
        &self.args
    }

    pub fn node(&self) -> &Node {
        &self.node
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
        let topic = self
            .node
            .create_topic(&name, MessageTypeName::new(M::PACKAGE, M::NAME), &qos)
            .map_err(dds(format!("topic {topic}")))?;
        self.node.create_publisher(&topic, Some(qos)).map_err(dds("publisher"))
    }

    /// A subscription whose arrivals wake [`NodeShell::wait`].
    pub fn subscription<M: RosMessage + 'static>(&mut self, topic: &str, qos: QosProfile) -> Result<Subscription<M>, ShellError> {
        let name = self.name_of(topic)?;
        let t = self
            .node
            .create_topic(&name, MessageTypeName::new(M::PACKAGE, M::NAME), &qos)
            .map_err(dds(format!("topic {topic}")))?;
        let mut sub = self.node.create_subscription(&t, Some(qos)).map_err(dds("subscription"))?;
        self.register(&mut sub, topic)?;
        Ok(sub)
    }

    /// A service server (`pkg/srv/Type`) whose requests wake [`NodeShell::wait`].
    pub fn server<Req, Resp>(&mut self, service: &str, package: &str, type_name: &str) -> Result<Server<Req, Resp>, ShellError>
    where
        Req: ros2_client::Message + Clone + 'static,
        Resp: ros2_client::Message + 'static,
    {
        let name = self.name_of(service)?;
        let mut server = self
            .node
            .create_server(ServiceMapping::Enhanced, &name, &ServiceTypeName::new(package, type_name), qos::services(), qos::services())
            .map_err(dds(format!("service {service}")))?;
        self.register(&mut server, service)?;
        Ok(server)
    }

    /// A service client (`pkg/srv/Type`).
    pub fn client<Req, Resp>(&mut self, service: &str, package: &str, type_name: &str) -> Result<ros2_client::Client<Req, Resp>, ShellError>
    where
        Req: ros2_client::Message + Clone + 'static,
        Resp: ros2_client::Message + 'static,
    {
        let name = self.name_of(service)?;
        let mut client = self
            .node
            .create_client(ServiceMapping::Enhanced, &name, &ServiceTypeName::new(package, type_name), qos::services(), qos::services())
            .map_err(dds(format!("client {service}")))?;
        self.register(&mut client, service)?;
        Ok(client)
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

    /// Sleeps until something arrives, a signal, or `timeout`. The caller then drains every
    /// subscription (the poll is edge-triggered).
    pub fn wait(&mut self, timeout: Duration) {
        // EINTR (a signal) is a normal wake-up: the caller checks `running()`.
        let _ = self.poll.poll(&mut self.events, Some(timeout));
    }
}

/// Installs the `tracing` subscriber: `--log-level` wins over `RUST_LOG`, default `info`.
pub fn init_logging(args: &RosArgs) {
    use tracing_subscriber::EnvFilter;
    let filter = match &args.log_level {
        Some(level) => EnvFilter::new(level),
        None => EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info")),
    };
    let _ = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).try_init();
}
