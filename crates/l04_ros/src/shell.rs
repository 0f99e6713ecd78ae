//! The thin runtime every node shares: a ROS 2 node on the middleware the environment picks
//! ([`crate::middleware`]: a loopback-only DDS participant unless the environment opens it,
//! or a Zenoh session), ROS 2 names (remaps, namespace), one `mio` poll for every
//! subscription and service, and SIGINT/SIGTERM turned into a clean stop.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use l04_msgs::RosMessage;
use l04_msgs::std_srvs::{TriggerRequest, TriggerResponse};
use ros2_client::dds::rustdds::mio1::{Events, Poll, Token, Waker};
use ros2_client::{Name, NodeOptions, QosProfile};

use crate::args::RosArgs;
use crate::error::ShellError;
use crate::middleware::raw::RawEndpoints;
use crate::middleware::{Client, Context, Endpoints, Middleware, Node, Publisher, Server, ServiceHalf, Subscription, Wake, open_context};
use crate::params::Declared;
use crate::params::ParamUpdates;
use crate::topics::{self, Topic};

/// A running node: publishers, subscriptions and services registered on one poll.
pub struct NodeShell {
    node: Node,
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

    /// A node that offers nothing but what is created on it: no parameter services and no
    /// /rosout (the gateway's network side, whose offer is exactly its topics and services).
    pub fn closed(context: Context, default_name: &str, args: RosArgs) -> Result<Self, ShellError> {
        Self::build(context, default_name, args, NodeOptions::new().enable_rosout(false).start_parameter_services(false))
    }

    fn build(context: Context, default_name: &str, args: RosArgs, options: NodeOptions) -> Result<Self, ShellError> {
        let name = args.node_name.clone().unwrap_or_else(|| default_name.to_owned());
        let namespace = args.namespace.clone().unwrap_or_else(|| "/".to_owned());
        let node = Node::new(context, &namespace, &name, options)?;
        let stop = Arc::new(AtomicBool::new(false));
        for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            signal_hook::flag::register(signal, Arc::clone(&stop)).map_err(ShellError::Signal)?;
        }
        let poll = Poll::new().map_err(|e| ShellError::Dds { context: "creating the poll".into(), message: e.to_string() })?;
        let waker =
            Waker::new(poll.registry(), Token(usize::MAX)).map_err(|e| ShellError::Dds { context: "creating the waker".into(), message: e.to_string() })?;
        Ok(Self { node, waker: Arc::new(waker), args, poll, events: Events::with_capacity(64), next_token: 0, stop, name, endpoints: Endpoints::default() })
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    pub fn args(&self) -> &RosArgs {
        &self.args
    }

    pub fn middleware(&self) -> Middleware {
        self.node.middleware()
    }

    /// Byte-level endpoints on this node's middleware (the recorder, bag play).
    pub fn raw_endpoints(&self) -> Result<RawEndpoints, ShellError> {
        RawEndpoints::new(&self.node)
    }

    /// Subscriptions matched with `publisher` (DDS) or on its topic in the graph (Zenoh).
    pub fn subscription_count<M: RosMessage>(&self, publisher: &Publisher<M>) -> usize {
        self.node.subscription_count(publisher)
    }

    /// Publishers this node's participant has discovered on `topic` (resolved as a
    /// subscription's would be), matched or not: e.g. to know an observer will hear a
    /// process that starts sending at once.
    pub fn publisher_count(&self, topic: &str) -> Result<usize, ShellError> {
        Ok(self.node.publisher_count(&self.name_of(topic)?))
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

    fn count_errors(&self, errors: &Arc<crate::middleware::EndpointErrors>) {
        self.endpoints.lock().unwrap_or_else(|e| e.into_inner()).push(Arc::clone(errors));
    }

    pub fn publisher<M: RosMessage>(&mut self, topic: &str, qos: QosProfile) -> Result<Publisher<M>, ShellError> {
        let name = self.name_of(topic)?;
        let publisher = self.node.publisher(&name, qos)?;
        self.count_errors(publisher.errors());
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
    pub fn diagnostics(&mut self, hardware_id: &str) -> Result<crate::stats::Diagnostics, ShellError> {
        let publisher = self.advertise(&topics::DIAGNOSTICS)?;
        Ok(crate::stats::Diagnostics::new(publisher, &self.name, hardware_id).with_endpoints(Arc::clone(&self.endpoints)))
    }

    /// A subscription whose arrivals wake [`NodeShell::wait`].
    pub fn subscription<M: RosMessage + 'static>(&mut self, topic: &str, qos: QosProfile) -> Result<Subscription<M>, ShellError> {
        let name = self.name_of(topic)?;
        let (token, registry, waker) = (Token(self.next_token), self.poll.registry(), &self.waker);
        self.next_token += 1;
        let subscription = self.node.subscription(&name, qos, Wake { registry, token, waker })?;
        self.count_errors(subscription.errors());
        Ok(subscription)
    }

    /// A service server (`pkg/srv/Type`) whose requests wake [`NodeShell::wait`].
    pub fn server<Req, Resp>(&mut self, service: &str, package: &str, type_name: &str) -> Result<Server<Req, Resp>, ShellError>
    where
        Req: ServiceHalf,
        Resp: ServiceHalf,
    {
        let name = self.name_of(service)?;
        let (token, registry, waker) = (Token(self.next_token), self.poll.registry(), &self.waker);
        self.next_token += 1;
        self.node.server(&name, package, type_name, Wake { registry, token, waker })
    }

    /// A service client (`pkg/srv/Type`) whose responses wake [`NodeShell::wait`].
    pub fn client<Req, Resp>(&mut self, service: &str, package: &str, type_name: &str) -> Result<Client<Req, Resp>, ShellError>
    where
        Req: ServiceHalf,
        Resp: ServiceHalf,
    {
        let name = self.name_of(service)?;
        let (token, registry, waker) = (Token(self.next_token), self.poll.registry(), &self.waker);
        self.next_token += 1;
        self.node.client(&name, package, type_name, Wake { registry, token, waker })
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
/// lines in a 20 s `sim.sh` run); their errors still show. The router's door says whom it
/// lets in for nothing (a session no access rule names), once per session; refused TLS
/// connections are zenoh_link_tls's warnings.
pub const QUIET_MIDDLEWARE: &str = "rustdds=error,ros2_client=warn,zenoh=warn,zenoh::net::routing::interceptor::access_control=info";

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
    use std::net::Ipv4Addr;

    use l04_msgs::l04_msgs::GaitState;

    use super::*;
    use crate::middleware::open_dds_context_on;
    use crate::qos;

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
