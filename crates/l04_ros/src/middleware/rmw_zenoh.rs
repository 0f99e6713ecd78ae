//! ROS 2 over Zenoh, laid out as rmw_zenoh lays it out, so `ros2` tools and rclcpp nodes on
//! `rmw_zenoh_cpp` and plain Zenoh peers see the suite's topics.
//!
//! Why not ros2-client's Zenoh backend: it puts an all-zero type hash in every key of a type
//! it does not know (all of ours), and an rmw_zenoh subscriber listens on the exact key with
//! the real hash, so it would receive nothing. Here the hash is the type's RIHS01 from
//! `l04_msgs` (computed from the definitions, tested against published hashes).
//!
//! What goes on the wire, per entity:
//! - data key `<domain>/<topic without the outer slashes>/<pkg>::msg::dds_::<Name>_/<RIHS01>`;
//!   payload = CDR with its 4-byte encapsulation header; attachment = sequence number (i64
//!   LE), source time in ns (i64 LE), length 16 then the 16-byte publisher GID;
//! - liveliness token `@ros2_lv/<domain>/<zid>/<node id>/<entity id>/<MP|MS|SS|SC>/<enclave>/
//!   <namespace>/<node>/<topic>/<type>/<hash>/<qos>` (names with `/` written as `%`), and
//!   `.../NN/<enclave>/<namespace>/<node>` for the node;
//! - services: a queryable on the service's key, the request as query payload, the reply on
//!   that key; the attachment names the request (sequence number, client GID).
//!
//! Subscriptions listen with `*` in the hash slot (any publisher of the topic and type).
//! Arrivals are queued (keep-last depth of the QoS) and wake the node's poll. A
//! transient-local publisher keeps its last samples and answers queries for them; a
//! transient-local subscription asks for them once when it is created (the latched mode).
//! Not served over Zenoh: the parameter services and /rosout (see docs/zenoh.md).

use std::collections::{HashMap, HashSet, VecDeque};
use std::marker::PhantomData;
use std::sync::atomic::{AtomicI64, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use l04_msgs::RosMessage;
use l04_msgs::cdr;
use ros2_client::QosProfile;
use ros2_client::dds::rustdds::mio1::Waker;
use ros2_client::qos::{Durability, History, Reliability};
use zenoh::Wait;
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::Subscriber;
use zenoh::qos::CongestionControl;
use zenoh::query::{ConsolidationMode, Query, QueryTarget, Queryable};
use zenoh::sample::{Sample, SampleKind};

pub use crate::error::ZenohError;
use crate::names::ros_type_name;

/// Liveliness tokens live under this prefix (rmw_zenoh's admin space).
pub const ADMIN_SPACE: &str = "@ros2_lv";

/// Keep-all subscriptions are still bounded: this many unread samples, then the oldest go.
const KEEP_ALL_LIMIT: usize = 100_000;

fn zerr<E: std::fmt::Display>(context: impl Into<String>) -> impl FnOnce(E) -> ZenohError {
    let context = context.into();
    move |e| ZenohError::Zenoh { context, message: e.to_string() }
}

/// `/a/b` → `%a%b`; the empty name → `%` (rmw_zenoh's mangling inside liveliness keys).
pub fn mangle(name: &str) -> String {
    if name.is_empty() { "%".to_owned() } else { name.replace('/', "%") }
}

/// The DDS-style type name rmw_zenoh puts in keys: `sensor_msgs::msg::dds_::JointState_`.
pub fn dds_type_name(package: &str, kind: &str, name: &str) -> String {
    format!("{package}::{kind}::dds_::{name}_")
}

/// The data key of a topic or service: `<domain>/<name without outer slashes>/<type>/<hash>`.
pub fn data_key(domain: u16, name: &str, dds_type: &str, hash: &str) -> String {
    format!("{domain}/{}/{dds_type}/{hash}", name.trim_matches('/'))
}

/// rmw_zenoh's compact QoS text in a liveliness key:
/// `reliability:durability:history,depth:deadline:lifespan:liveliness,lease` with defaults
/// (reliable, volatile, keep-last, automatic, infinite durations) left empty.
pub fn qos_key(qos: &QosProfile) -> String {
    let reliability = match qos.reliability {
        Reliability::BestEffort => "2",
        Reliability::Reliable { .. } => "",
    };
    let durability = match qos.durability {
        Durability::TransientLocal => "1",
        Durability::Volatile => "",
    };
    let (history, depth) = match qos.history {
        History::KeepLast { depth } => ("", depth),
        History::KeepAll => ("2", 0),
    };
    format!("{reliability}:{durability}:{history},{depth}:,:,:,,")
}

/// The 33-byte attachment rmw_zenoh puts on every sample and query.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Attachment {
    pub sequence_number: i64,
    pub source_timestamp_ns: i64,
    pub gid: [u8; 16],
}

impl Attachment {
    pub fn to_bytes(self) -> Vec<u8> {
        let mut out = Vec::with_capacity(33);
        out.extend_from_slice(&self.sequence_number.to_le_bytes());
        out.extend_from_slice(&self.source_timestamp_ns.to_le_bytes());
        out.push(16); // the GID's length, as zenoh-ext serializes a [u8; 16]
        out.extend_from_slice(&self.gid);
        out
    }

    pub fn from_bytes(bytes: &[u8]) -> Result<Self, ZenohError> {
        if bytes.len() != 33 || bytes[16] != 16 {
            return Err(ZenohError::Attachment(bytes.len()));
        }
        let word = |i: usize| i64::from_le_bytes(bytes[i..i + 8].try_into().expect("8 bytes"));
        Ok(Self { sequence_number: word(0), source_timestamp_ns: word(8), gid: bytes[17..33].try_into().expect("16 bytes") })
    }
}

fn now_ns() -> i64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos() as i64).unwrap_or(0)
}

/// A 16-byte GID from the entity's liveliness key (unique per entity, like rmw_zenoh's).
fn gid_of(liveliness_key: &str) -> [u8; 16] {
    use sha2::Digest;
    let digest = sha2::Sha256::digest(liveliness_key.as_bytes());
    digest[..16].try_into().expect("16 bytes")
}

/// Who is on the graph, from every liveliness token of the domain.
#[derive(Default)]
struct Graph {
    tokens: Mutex<HashSet<String>>,
    /// Transient-local subscriptions, asked again for latched samples whenever a publisher of
    /// their topic appears: a query sent before the session knew the publisher gets nothing.
    latched: Mutex<Vec<LatchWatch>>,
}

struct LatchWatch {
    /// The topic as it appears in tokens (mangled).
    topic: String,
    /// Asks the publishers; false once the subscription is gone.
    ask: Box<dyn Fn() -> bool + Send + Sync>,
}

/// The fields of an entity's liveliness token (`@ros2_lv/<domain>/<zid>/<node id>/<entity
/// id>/<kind>/<enclave>/<namespace>/<node>/<name>/<type>/<hash>/<qos>`); `None` for a node's
/// token or anything else.
struct EntityToken<'a> {
    kind: &'a str,
    /// The topic or service, mangled (`%joint_states`).
    name: &'a str,
    dds_type: &'a str,
    hash: &'a str,
    qos: &'a str,
}

impl<'a> EntityToken<'a> {
    fn parse(key: &'a str) -> Option<Self> {
        let parts: Vec<&str> = key.split('/').collect();
        if parts.len() < 13 || parts[0] != ADMIN_SPACE || parts[5] == "NN" {
            return None;
        }
        Some(Self { kind: parts[5], name: parts[9], dds_type: parts[10], hash: parts[11], qos: parts[12] })
    }
}

impl Graph {
    fn update(&self, sample: &Sample) {
        let key = sample.key_expr().as_str().to_owned();
        let new_publisher = EntityToken::parse(&key).filter(|t| sample.kind() == SampleKind::Put && t.kind == "MP").map(|t| t.name.to_owned());
        {
            let mut tokens = lock(&self.tokens);
            match sample.kind() {
                SampleKind::Put => tokens.insert(key),
                SampleKind::Delete => tokens.remove(&key),
            };
        }
        if let Some(topic) = new_publisher {
            lock(&self.latched).retain(|watch| watch.topic != topic || (watch.ask)());
        }
    }

    fn watch_latched(&self, topic: &str, ask: Box<dyn Fn() -> bool + Send + Sync>) {
        lock(&self.latched).push(LatchWatch { topic: mangle(topic), ask });
    }

    /// Entities of `kind` (MP, MS, SS, SC) on `name` (fully qualified).
    fn count(&self, kind: &str, name: &str) -> usize {
        let mangled = mangle(name);
        lock(&self.tokens).iter().filter(|key| EntityToken::parse(key).is_some_and(|t| t.kind == kind && t.name == mangled)).count()
    }
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A callback that panicked holding the lock left plain data behind: still usable.
    m.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// A publisher as its liveliness token describes it.
#[derive(Clone, Debug, PartialEq)]
pub struct GraphPublisher {
    /// The fully qualified topic, `/joint_states`.
    pub topic: String,
    /// `pkg/msg/Name`.
    pub type_name: Option<String>,
    pub dds_type_name: String,
    pub type_hash: String,
    pub reliable: bool,
    pub transient_local: bool,
    /// The GID its samples carry in their attachments (derived from the token, as ours are).
    pub gid: [u8; 16],
}

impl GraphPublisher {
    fn parse(key: &str) -> Option<Self> {
        let token = EntityToken::parse(key).filter(|t| t.kind == "MP")?;
        let mut qos = token.qos.split(':');
        let reliable = qos.next() != Some("2");
        let transient_local = qos.next() == Some("1");
        Some(Self {
            topic: token.name.replace('%', "/"),
            type_name: ros_type_name(token.dds_type),
            dds_type_name: token.dds_type.to_owned(),
            type_hash: token.hash.to_owned(),
            reliable,
            transient_local,
            gid: gid_of(key),
        })
    }
}

/// One Zenoh session per process (a ROS 2 context), shared by its nodes.
pub struct ZenohContext {
    session: zenoh::Session,
    domain: u16,
    zid: String,
    next_node_id: AtomicU64,
    graph: Arc<Graph>,
    _graph_subscriber: Subscriber<()>,
}

impl ZenohContext {
    /// Opens a session with `config` on ROS domain `domain` and starts following the graph.
    pub fn open(domain: u16, config: zenoh::Config) -> Result<Arc<Self>, ZenohError> {
        let session = zenoh::open(config).wait().map_err(zerr("opening the session"))?;
        let zid = session.zid().to_string();
        let graph = Arc::new(Graph::default());
        let follower = Arc::clone(&graph);
        let graph_subscriber = session
            .liveliness()
            .declare_subscriber(format!("{ADMIN_SPACE}/{domain}/**"))
            .history(true)
            .callback(move |sample| follower.update(&sample))
            .wait()
            .map_err(zerr("following the graph"))?;
        Ok(Arc::new(Self { session, domain, zid, next_node_id: AtomicU64::new(0), graph, _graph_subscriber: graph_subscriber }))
    }

    pub fn session(&self) -> &zenoh::Session {
        &self.session
    }

    pub fn domain(&self) -> u16 {
        self.domain
    }

    /// Subscriptions on the graph for the fully qualified topic `name`.
    pub fn subscription_count(&self, name: &str) -> usize {
        self.graph.count("MS", name)
    }

    /// Publishers on the graph for the fully qualified topic `name`.
    pub fn publisher_count(&self, name: &str) -> usize {
        self.graph.count("MP", name)
    }

    /// Every publisher on the graph, from its liveliness token.
    pub fn publishers(&self) -> Vec<GraphPublisher> {
        lock(&self.graph.tokens).iter().filter_map(|key| GraphPublisher::parse(key)).collect()
    }

    /// Service servers on the graph for the fully qualified service `name`.
    pub fn server_count(&self, name: &str) -> usize {
        self.graph.count("SS", name)
    }
}

/// A node: its liveliness token and the ids of its entities.
pub struct ZenohNode {
    context: Arc<ZenohContext>,
    node_id: u64,
    namespace: String,
    name: String,
    next_entity_id: AtomicU64,
    _token: LivelinessToken,
}

/// What an entity is, for its liveliness token.
#[derive(Clone, Copy)]
enum Entity {
    Publisher,
    Subscription,
    Server,
    Client,
}

impl Entity {
    fn code(self) -> &'static str {
        match self {
            Entity::Publisher => "MP",
            Entity::Subscription => "MS",
            Entity::Server => "SS",
            Entity::Client => "SC",
        }
    }
}

impl ZenohNode {
    pub fn new(context: Arc<ZenohContext>, namespace: &str, name: &str) -> Result<Self, ZenohError> {
        let node_id = context.next_node_id.fetch_add(1, Ordering::Relaxed);
        let key =
            format!("{ADMIN_SPACE}/{}/{}/{node_id}/{node_id}/NN/%/{}/{}", context.domain, context.zid, mangle(namespace.trim_end_matches('/')), mangle(name));
        let token = context.session.liveliness().declare_token(key).wait().map_err(zerr("declaring the node"))?;
        Ok(Self { context, node_id, namespace: namespace.to_owned(), name: name.to_owned(), next_entity_id: AtomicU64::new(1), _token: token })
    }

    pub fn context(&self) -> &Arc<ZenohContext> {
        &self.context
    }

    /// Declares the entity's liveliness token; returns it with the entity's GID.
    fn announce(&self, entity: Entity, name: &str, dds_type: &str, hash: &str, qos: &QosProfile) -> Result<(LivelinessToken, [u8; 16]), ZenohError> {
        let entity_id = self.next_entity_id.fetch_add(1, Ordering::Relaxed);
        let key = format!(
            "{ADMIN_SPACE}/{}/{}/{}/{entity_id}/{}/%/{}/{}/{}/{dds_type}/{hash}/{}",
            self.context.domain,
            self.context.zid,
            self.node_id,
            entity.code(),
            mangle(self.namespace.trim_end_matches('/')),
            mangle(&self.name),
            mangle(name),
            qos_key(qos)
        );
        let token = self.context.session.liveliness().declare_token(&key).wait().map_err(zerr(format!("announcing {name}")))?;
        Ok((token, gid_of(&key)))
    }

    pub fn publisher<M: RosMessage>(&self, name: &str, qos: &QosProfile) -> Result<ZenohPublisher<M>, ZenohError> {
        Ok(ZenohPublisher { raw: self.raw_publisher(name, &M::type_name(), qos)?, _type: PhantomData })
    }

    /// A publisher of serialized messages (CDR with the encapsulation header) of `type_name`
    /// (`pkg/msg/Name`, a type l04_msgs knows: its hash goes into the key).
    pub fn raw_publisher(&self, name: &str, type_name: &str, qos: &QosProfile) -> Result<ZenohRawPublisher, ZenohError> {
        let (dds_type, hash) = message_type(type_name)?;
        let key = data_key(self.context.domain, name, &dds_type, &hash);
        // A reliable keep-all topic blocks the sender when the network is congested, as in
        // rmw_zenoh; everything else drops the sample rather than stall a control loop.
        let congestion = match (qos.reliability, qos.history) {
            (Reliability::Reliable { .. }, History::KeepAll) => CongestionControl::Block,
            _ => CongestionControl::Drop,
        };
        let publisher = self.context.session.declare_publisher(key.clone()).congestion_control(congestion).wait().map_err(zerr(format!("publisher {name}")))?;
        // The cache answers before the token tells anyone to ask.
        let cache = match qos.durability {
            Durability::TransientLocal => Some(LatchCache::declare(&self.context.session, &key, depth(qos))?),
            Durability::Volatile => None,
        };
        let (token, gid) = self.announce(Entity::Publisher, name, &dds_type, &hash, qos)?;
        Ok(ZenohRawPublisher { publisher, sequence: AtomicI64::new(0), gid, cache, name: name.to_owned(), _token: token })
    }

    pub fn subscription<M: RosMessage>(&self, name: &str, qos: &QosProfile, waker: Arc<Waker>) -> Result<ZenohSubscription<M>, ZenohError> {
        let raw = self.raw_subscription(name, &M::type_name(), qos)?;
        raw.inbox.set_waker(Some(waker));
        Ok(ZenohSubscription { raw, _type: PhantomData })
    }

    /// A subscription keeping what arrives as serialized messages with their attachments
    /// (the recorder's). Nothing wakes a poll until [`ZenohRawSubscription::set_waker`].
    pub fn raw_subscription(&self, name: &str, type_name: &str, qos: &QosProfile) -> Result<ZenohRawSubscription, ZenohError> {
        let (dds_type, hash) = message_type(type_name)?;
        let key = data_key(self.context.domain, name, &dds_type, "*");
        let inbox = Arc::new(Inbox::new(depth(qos)));
        let arrivals = Arc::clone(&inbox);
        let subscriber = self
            .context
            .session
            .declare_subscriber(key.clone())
            .callback(move |sample| arrivals.push(Arrival::of(&sample)))
            .wait()
            .map_err(zerr(format!("subscription {name}")))?;
        let (token, _) = self.announce(Entity::Subscription, name, &dds_type, &hash, qos)?;
        if qos.durability == Durability::TransientLocal {
            // The latched samples of the publishers there before us: asked now, and again
            // when a publisher appears (what was already delivered is not delivered again).
            let (session, late) = (self.context.session.clone(), Arc::downgrade(&inbox));
            let ask = move || {
                let Some(inbox) = late.upgrade() else { return false };
                let asked = session
                    .get(key.clone())
                    .target(QueryTarget::All)
                    .consolidation(ConsolidationMode::None)
                    .callback(move |reply| {
                        if let Ok(sample) = reply.result() {
                            inbox.push_latched(Arrival::of(sample));
                        }
                    })
                    .wait();
                if let Err(e) = asked {
                    tracing::warn!("asking for latched samples: {e}");
                }
                true
            };
            ask();
            self.context.graph.watch_latched(name, Box::new(ask));
        }
        Ok(ZenohRawSubscription { inbox, _subscriber: subscriber, _token: token })
    }

    pub fn server<Req: RosMessage, Resp: RosMessage>(
        &self,
        name: &str,
        package: &str,
        type_name: &str,
        waker: Arc<Waker>,
    ) -> Result<ZenohServer<Req, Resp>, ZenohError> {
        let (dds_type, hash) = service_type(package, type_name)?;
        let key = data_key(self.context.domain, name, &dds_type, &hash);
        let requests: Arc<Mutex<VecDeque<Query>>> = Arc::default();
        let queue = Arc::clone(&requests);
        let queryable = self
            .context
            .session
            .declare_queryable(key)
            // Complete: it answers the whole key, so rmw_zenoh clients (which ask complete
            // queryables only) find it.
            .complete(true)
            .callback(move |query| {
                lock(&queue).push_back(query);
                let _ = waker.wake();
            })
            .wait()
            .map_err(zerr(format!("service {name}")))?;
        let (token, gid) = self.announce(Entity::Server, name, &dds_type, &hash, &crate::qos::services())?;
        Ok(ZenohServer { requests, pending: Mutex::default(), next_id: AtomicI64::new(1), gid, _queryable: queryable, _token: token, _type: PhantomData })
    }

    pub fn client<Req: RosMessage, Resp: RosMessage>(
        &self,
        name: &str,
        package: &str,
        type_name: &str,
        waker: Arc<Waker>,
    ) -> Result<ZenohClient<Req, Resp>, ZenohError> {
        let (dds_type, hash) = service_type(package, type_name)?;
        let key = data_key(self.context.domain, name, &dds_type, &hash);
        let (token, gid) = self.announce(Entity::Client, name, &dds_type, &hash, &crate::qos::services())?;
        Ok(ZenohClient {
            session: self.context.session.clone(),
            key,
            sequence: AtomicI64::new(0),
            gid,
            responses: Arc::default(),
            waker,
            _token: token,
            _type: PhantomData,
        })
    }
}

/// The key's type name and hash of interface type `pkg/msg/Name` (or `pkg/srv/Name`).
fn message_type(type_name: &str) -> Result<(String, String), ZenohError> {
    let bad = |message: String| ZenohError::TypeHash { type_name: type_name.to_owned(), message };
    let hash = l04_msgs::type_description::Registry::builtin().type_hash(type_name).map_err(|e| bad(e.to_string()))?;
    let mut parts = type_name.split('/');
    match (parts.next(), parts.next(), parts.next(), parts.next()) {
        (Some(package), Some(kind), Some(name), None) => Ok((dds_type_name(package, kind, name), hash)),
        _ => Err(bad("not pkg/msg/Name or pkg/srv/Name".into())),
    }
}

/// The key's type name and hash of service `package/srv/type_name`.
fn service_type(package: &str, type_name: &str) -> Result<(String, String), ZenohError> {
    message_type(&format!("{package}/srv/{type_name}"))
}

fn depth(qos: &QosProfile) -> usize {
    match qos.history {
        History::KeepLast { depth } => depth.max(1),
        History::KeepAll => KEEP_ALL_LIMIT,
    }
}

/// One received sample: the payload (CDR with its header), when it arrived, and what its
/// attachment says (sequence number, source time, publisher GID) if it had rmw_zenoh's.
#[derive(Clone, Debug)]
pub struct Arrival {
    pub payload: Vec<u8>,
    pub received_ns: u64,
    pub attachment: Option<Attachment>,
}

impl Arrival {
    fn of(sample: &Sample) -> Self {
        Self {
            payload: sample.payload().to_bytes().into_owned(),
            received_ns: now_ns().max(0) as u64,
            attachment: sample.attachment().and_then(|a| Attachment::from_bytes(&a.to_bytes()).ok()),
        }
    }
}

/// Arrivals waiting for `take`, keep-last `depth`; each one wakes the poll if there is one.
struct Inbox {
    queue: Mutex<VecDeque<Arrival>>,
    depth: usize,
    waker: Mutex<Option<Arc<Waker>>>,
    /// The newest sequence number seen from each publisher (by GID): a latched sample that
    /// was asked for twice, or that also arrived live, is delivered once.
    newest: Mutex<HashMap<[u8; 16], i64>>,
}

impl Inbox {
    fn new(depth: usize) -> Self {
        Self { queue: Mutex::new(VecDeque::new()), depth, waker: Mutex::new(None), newest: Mutex::default() }
    }

    fn set_waker(&self, waker: Option<Arc<Waker>>) {
        *lock(&self.waker) = waker;
    }

    /// A latched sample from a publisher's cache: dropped if that publisher's sample with
    /// this or a later sequence number already came.
    fn push_latched(&self, arrival: Arrival) {
        self.deliver(arrival, true);
    }

    fn push(&self, arrival: Arrival) {
        self.deliver(arrival, false);
    }

    fn deliver(&self, arrival: Arrival, latched: bool) {
        if let Some(a) = arrival.attachment {
            // Checked and updated under one lock: a live sample and its cached copy racing.
            let mut newest = lock(&self.newest);
            let seen = newest.entry(a.gid).or_insert(i64::MIN);
            if latched && *seen >= a.sequence_number {
                return;
            }
            *seen = (*seen).max(a.sequence_number);
        }
        {
            let mut queue = lock(&self.queue);
            if queue.len() == self.depth {
                queue.pop_front();
            }
            queue.push_back(arrival);
        }
        if let Some(waker) = lock(&self.waker).as_ref() {
            let _ = waker.wake();
        }
    }

    fn pop(&self) -> Option<Arrival> {
        lock(&self.queue).pop_front()
    }
}

/// A transient-local publisher's last samples, served to late subscriptions' queries.
struct LatchCache {
    samples: Arc<Mutex<VecDeque<(Vec<u8>, Vec<u8>)>>>,
    depth: usize,
    _queryable: Queryable<()>,
}

impl LatchCache {
    fn declare(session: &zenoh::Session, key: &str, depth: usize) -> Result<Self, ZenohError> {
        let samples: Arc<Mutex<VecDeque<(Vec<u8>, Vec<u8>)>>> = Arc::default();
        let served = Arc::clone(&samples);
        let reply_key = key.to_owned();
        let queryable = session
            .declare_queryable(key)
            .callback(move |query| {
                for (payload, attachment) in lock(&served).iter() {
                    let _ = query.reply(reply_key.clone(), payload.clone()).attachment(attachment.clone()).wait();
                }
            })
            .wait()
            .map_err(zerr(format!("latching {key}")))?;
        Ok(Self { samples, depth, _queryable: queryable })
    }

    fn keep(&self, payload: Vec<u8>, attachment: Vec<u8>) {
        let mut samples = lock(&self.samples);
        if samples.len() == self.depth {
            samples.pop_front();
        }
        samples.push_back((payload, attachment));
    }
}

pub struct ZenohRawPublisher {
    publisher: zenoh::pubsub::Publisher<'static>,
    sequence: AtomicI64,
    gid: [u8; 16],
    cache: Option<LatchCache>,
    name: String,
    _token: LivelinessToken,
}

impl ZenohRawPublisher {
    /// Sends one serialized message (CDR with its encapsulation header).
    pub fn put(&self, payload: Vec<u8>) -> Result<(), ZenohError> {
        let sequence_number = self.sequence.fetch_add(1, Ordering::Relaxed) + 1;
        let attachment = Attachment { sequence_number, source_timestamp_ns: now_ns(), gid: self.gid }.to_bytes();
        if let Some(cache) = &self.cache {
            cache.keep(payload.clone(), attachment.clone());
        }
        self.publisher.put(payload).attachment(attachment).wait().map_err(zerr(format!("publishing {}", self.name)))
    }

    /// The topic's fully qualified name.
    pub fn name(&self) -> &str {
        &self.name
    }
}

pub struct ZenohPublisher<M> {
    raw: ZenohRawPublisher,
    _type: PhantomData<fn(M)>,
}

impl<M: RosMessage> ZenohPublisher<M> {
    pub fn publish(&self, message: &M) -> Result<(), ZenohError> {
        self.raw.put(cdr::serialize(message)?)
    }

    /// The topic's fully qualified name.
    pub fn name(&self) -> &str {
        self.raw.name()
    }
}

pub struct ZenohRawSubscription {
    inbox: Arc<Inbox>,
    _subscriber: Subscriber<()>,
    _token: LivelinessToken,
}

impl ZenohRawSubscription {
    pub fn take(&self) -> Option<Arrival> {
        self.inbox.pop()
    }

    /// Who to wake at each arrival (`None`: nobody).
    pub fn set_waker(&self, waker: Option<Arc<Waker>>) {
        self.inbox.set_waker(waker);
    }
}

pub struct ZenohSubscription<M> {
    raw: ZenohRawSubscription,
    _type: PhantomData<fn() -> M>,
}

impl<M: RosMessage> ZenohSubscription<M> {
    /// The oldest unread message; an undecodable one is an error (and is gone).
    pub fn take(&self) -> Result<Option<M>, ZenohError> {
        match self.raw.take() {
            None => Ok(None),
            Some(arrival) => Ok(Some(cdr::deserialize(&arrival.payload)?)),
        }
    }
}

pub struct ZenohServer<Req, Resp> {
    requests: Arc<Mutex<VecDeque<Query>>>,
    /// Queries taken but not answered yet, by the id handed to the caller.
    pending: Mutex<HashMap<i64, Query>>,
    next_id: AtomicI64,
    gid: [u8; 16],
    _queryable: Queryable<()>,
    _token: LivelinessToken,
    _type: PhantomData<fn(Req) -> Resp>,
}

impl<Req: RosMessage, Resp: RosMessage> ZenohServer<Req, Resp> {
    /// The next request: its id for [`send_response`](Self::send_response), and the request.
    /// A request that does not decode is answered with an error reply and skipped.
    pub fn receive_request(&self) -> Result<Option<(i64, Req)>, ZenohError> {
        loop {
            let Some(query) = lock(&self.requests).pop_front() else { return Ok(None) };
            let payload = query.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
            match cdr::deserialize::<Req>(&payload) {
                Ok(request) => {
                    let id = self.next_id.fetch_add(1, Ordering::Relaxed);
                    lock(&self.pending).insert(id, query);
                    return Ok(Some((id, request)));
                }
                Err(e) => {
                    let _ = query.reply_err(format!("request does not decode: {e}")).wait();
                }
            }
        }
    }

    pub fn send_response(&self, id: i64, response: &Resp) -> Result<(), ZenohError> {
        let Some(query) = lock(&self.pending).remove(&id) else {
            return Err(ZenohError::Zenoh { context: "answering a request".into(), message: format!("no pending request {id}") });
        };
        let payload = cdr::serialize(response)?;
        // The request's attachment identifies it to the client (its sequence number and GID).
        let attachment = match query.attachment().map(|a| Attachment::from_bytes(&a.to_bytes())) {
            Some(Ok(request)) => Attachment { source_timestamp_ns: now_ns(), ..request },
            _ => Attachment { sequence_number: id, source_timestamp_ns: now_ns(), gid: self.gid },
        };
        let key = query.key_expr().clone();
        query.reply(key, payload).attachment(attachment.to_bytes()).wait().map_err(zerr("answering a request"))
    }
}

pub struct ZenohClient<Req, Resp> {
    session: zenoh::Session,
    key: String,
    sequence: AtomicI64,
    gid: [u8; 16],
    responses: Arc<Mutex<VecDeque<(i64, Vec<u8>)>>>,
    waker: Arc<Waker>,
    _token: LivelinessToken,
    _type: PhantomData<fn(Req) -> Resp>,
}

impl<Req: RosMessage, Resp: RosMessage> ZenohClient<Req, Resp> {
    /// Sends a request; its answer arrives at [`receive_response`](Self::receive_response)
    /// with the returned id.
    pub fn send_request(&self, request: &Req) -> Result<i64, ZenohError> {
        let payload = cdr::serialize(request)?;
        let id = self.sequence.fetch_add(1, Ordering::Relaxed) + 1;
        let attachment = Attachment { sequence_number: id, source_timestamp_ns: now_ns(), gid: self.gid }.to_bytes();
        let responses = Arc::clone(&self.responses);
        let waker = Arc::clone(&self.waker);
        self.session
            .get(self.key.clone())
            .payload(payload)
            .attachment(attachment)
            .target(QueryTarget::AllComplete)
            .consolidation(ConsolidationMode::None)
            .timeout(Duration::from_secs(10))
            .callback(move |reply| {
                if let Ok(sample) = reply.result() {
                    lock(&responses).push_back((id, sample.payload().to_bytes().into_owned()));
                    let _ = waker.wake();
                }
            })
            .wait()
            .map_err(zerr("sending a request"))?;
        Ok(id)
    }

    pub fn receive_response(&self) -> Result<Option<(i64, Resp)>, ZenohError> {
        let Some((id, payload)) = lock(&self.responses).pop_front() else { return Ok(None) };
        Ok(Some((id, cdr::deserialize(&payload)?)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_attachment_is_33_bytes_in_rmw_zenoh_order_and_round_trips() {
        let a = Attachment { sequence_number: 7, source_timestamp_ns: 0x0102_0304_0506_0708, gid: [0xab; 16] };
        let bytes = a.to_bytes();
        assert_eq!(bytes.len(), 33);
        assert_eq!(&bytes[..8], &7i64.to_le_bytes());
        assert_eq!(&bytes[8..16], &0x0102_0304_0506_0708i64.to_le_bytes());
        assert_eq!(bytes[16], 16);
        assert_eq!(Attachment::from_bytes(&bytes).unwrap(), a);
        assert!(Attachment::from_bytes(&bytes[..32]).is_err());
    }

    #[test]
    fn keys_and_names_are_laid_out_as_rmw_zenoh_does() {
        use l04_msgs::sensor_msgs::JointState;
        let dds = dds_type_name(JointState::PACKAGE, JointState::KIND, JointState::NAME);
        assert_eq!(dds, "sensor_msgs::msg::dds_::JointState_");
        let hash = JointState::type_hash().unwrap();
        assert_eq!(
            data_key(0, "/joint_states", &dds, &hash),
            "0/joint_states/sensor_msgs::msg::dds_::JointState_/RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e"
        );
        assert_eq!(data_key(3, "/hw/motor_state", "t", "h"), "3/hw/motor_state/t/h");
        assert_eq!(mangle("/hw/motor_state"), "%hw%motor_state");
        assert_eq!(mangle(""), "%");
        let (srv, srv_hash) = service_type("std_srvs", "Trigger").unwrap();
        assert_eq!(srv, "std_srvs::srv::dds_::Trigger_");
        assert_eq!(srv_hash, "RIHS01_eeff2cd6fa5ad9d27cdf4dec64818317839b62f212a91e6b5304b634b2062c5f");
    }

    fn arrival(gid: u8, sequence_number: i64) -> Arrival {
        Arrival {
            payload: vec![sequence_number as u8],
            received_ns: 0,
            attachment: Some(Attachment { sequence_number, source_timestamp_ns: 0, gid: [gid; 16] }),
        }
    }

    #[test]
    fn a_latched_sample_is_delivered_once_and_keep_last_drops_the_oldest() {
        let inbox = Inbox::new(3);
        inbox.push(arrival(1, 1));
        inbox.push_latched(arrival(1, 1)); // the cached copy of what came live
        inbox.push_latched(arrival(2, 5)); // another publisher's latched sample: new
        inbox.push_latched(arrival(2, 5)); // asked twice
        inbox.push_latched(arrival(1, 2)); // newer than what came from publisher 1
        let got: Vec<(u8, i64)> = std::iter::from_fn(|| inbox.pop()).map(|a| (a.attachment.unwrap().gid[0], a.attachment.unwrap().sequence_number)).collect();
        assert_eq!(got, [(1, 1), (2, 5), (1, 2)]);
        for seq in 10..15 {
            inbox.push(arrival(3, seq));
        }
        let kept: Vec<i64> = std::iter::from_fn(|| inbox.pop()).map(|a| a.attachment.unwrap().sequence_number).collect();
        assert_eq!(kept, [12, 13, 14]);
    }

    #[test]
    fn a_publisher_token_is_read_back() {
        let key = "@ros2_lv/7/zid1/0/3/MP/%/%/bridge/%joint_states/sensor_msgs::msg::dds_::JointState_/RIHS01_ab/2:1:,10:,:,:,,";
        let p = GraphPublisher::parse(key).unwrap();
        assert_eq!(p.topic, "/joint_states");
        assert_eq!(p.type_name.as_deref(), Some("sensor_msgs/msg/JointState"));
        assert_eq!(p.type_hash, "RIHS01_ab");
        assert!(!p.reliable && p.transient_local);
        assert_eq!(p.gid, gid_of(key));
        assert!(GraphPublisher::parse(&key.replace("/MP/", "/MS/")).is_none());
        assert!(GraphPublisher::parse("@ros2_lv/7/zid1/0/0/NN/%/%/bridge").is_none());
    }

    #[test]
    fn the_qos_text_leaves_defaults_empty() {
        assert_eq!(qos_key(&crate::qos::control()), "::,10:,:,:,,");
        assert_eq!(qos_key(&crate::qos::latched()), ":1:,1:,:,:,,");
        let best_effort = crate::qos::control().reliability(Reliability::BestEffort).history(History::KeepAll);
        assert_eq!(qos_key(&best_effort), "2::2,0:,:,:,,");
    }
}
