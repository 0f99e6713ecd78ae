//! The DDS backend (ros2-client over RustDDS): the participant, the node and its spinner,
//! and the typed entities, with the one rule RustDDS needs from us (an own-participant topic
//! may not be read and written).

use std::net::Ipv4Addr;

use l04_msgs::RosMessage;
use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::{MessageTypeName, Name, NodeName, NodeOptions, QosProfile, ServiceMapping, ServiceTypeName};

use crate::error::ShellError;
use crate::qos;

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

pub(crate) fn dds<E: std::fmt::Display>(context: impl Into<String>) -> impl FnOnce(E) -> ShellError {
    let context = context.into();
    move |e| ShellError::Dds { context, message: e.to_string() }
}

/// A DDS participant's context on `domain`, reachable on the interfaces with these addresses
/// only (empty: every interface).
pub fn participant_context(domain: u16, interfaces: &[Ipv4Addr]) -> Result<ros2_client::Context, ShellError> {
    let builder = DomainParticipantBuilder::new(domain);
    let builder = if interfaces.is_empty() { builder } else { builder.with_only_networks(interfaces.iter().copied()) };
    let participant = builder.build().map_err(dds("creating the participant"))?;
    ros2_client::Context::from_domain_participant(participant).map_err(dds("creating the context"))
}

/// A service's request or response type, as both middlewares carry it.
pub trait ServiceHalf: RosMessage + ros2_client::Message + Clone + 'static {}
impl<T: RosMessage + ros2_client::Message + Clone + 'static> ServiceHalf for T {}

/// A node on a DDS participant, its spinner running on its own thread.
pub struct DdsNode {
    node: ros2_client::Node,
    context: ros2_client::Context,
}

impl DdsNode {
    pub fn new(context: ros2_client::Context, name: NodeName, options: NodeOptions) -> Result<Self, ShellError> {
        let thread = format!("{}-spin", name.base_name());
        let mut node = context.new_node(name, options).map_err(|e| ShellError::Dds { context: "creating the node".into(), message: format!("{e:?}") })?;
        let spinner = node.spinner().map_err(dds("creating the spinner"))?;
        std::thread::Builder::new()
            .name(thread)
            .spawn(move || futures::executor::block_on(spinner.spin()))
            .map_err(|e| ShellError::Dds { context: "spawning the spinner".into(), message: e.to_string() })?;
        Ok(Self { node, context })
    }

    pub fn context(&self) -> &ros2_client::Context {
        &self.context
    }

    pub fn publisher<M: RosMessage>(&mut self, name: &Name, qos: QosProfile) -> Result<ros2_client::Publisher<M>, ShellError> {
        claim_dds_topic(&self.context, name, Direction::Publishes)?;
        let t = self.node.create_topic(name, MessageTypeName::new(M::PACKAGE, M::NAME), &qos).map_err(dds(format!("topic {name}")))?;
        self.node.create_publisher(&t, Some(qos)).map_err(dds("publisher"))
    }

    pub fn subscription<M: RosMessage + 'static>(&mut self, name: &Name, qos: QosProfile) -> Result<ros2_client::Subscription<M>, ShellError> {
        claim_dds_topic(&self.context, name, Direction::Subscribes)?;
        let t = self.node.create_topic(name, MessageTypeName::new(M::PACKAGE, M::NAME), &qos).map_err(dds(format!("topic {name}")))?;
        self.node.create_subscription(&t, Some(qos)).map_err(dds("subscription"))
    }

    pub fn server<Req: ServiceHalf, Resp: ServiceHalf>(
        &mut self,
        name: &Name,
        package: &str,
        type_name: &str,
    ) -> Result<ros2_client::Server<Req, Resp>, ShellError> {
        self.node
            .create_server(ServiceMapping::Enhanced, name, &ServiceTypeName::new(package, type_name), qos::services(), qos::services())
            .map_err(dds(format!("service {name}")))
    }

    pub fn client<Req: ServiceHalf, Resp: ServiceHalf>(
        &mut self,
        name: &Name,
        package: &str,
        type_name: &str,
    ) -> Result<ros2_client::Client<Req, Resp>, ShellError> {
        self.node
            .create_client(ServiceMapping::Enhanced, name, &ServiceTypeName::new(package, type_name), qos::services(), qos::services())
            .map_err(dds(format!("client {name}")))
    }

    pub fn subscription_count<M: RosMessage>(&self, publisher: &ros2_client::Publisher<M>) -> usize {
        publisher.get_subscription_count(&self.node)
    }

    pub fn publisher_count(&self, name: &Name) -> usize {
        self.node.publisher_count(&name.to_string())
    }
}
