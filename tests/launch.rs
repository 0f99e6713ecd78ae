//! Launching the real node processes for a test, and a probe node that watches them.
//!
//! Each [`Suite`] gets its own ROS domain (so suites in parallel test binaries do not see
//! each other), loopback-only discovery, a log file per process, and kills every process
//! it started when dropped, even when the test fails.
//!
//! The middleware is the test process's `RMW_IMPLEMENTATION`: unset → DDS; `rmw_zenoh_cpp` →
//! Zenoh, with a router of the suite's own on a loopback port derived from its domain, and
//! every process (nodes and probe) connected to it.

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use l04_msgs::RosMessage;
use l04_msgs::diagnostic_msgs::DiagnosticArray;
use l04_msgs::std_srvs::TriggerResponse;
use l04_ros::Subscription;
use l04_ros::topics::{self, Topic};
use l04_ros::{Context, Middleware, NodeShell, RosArgs};
use ros2_client::QosProfile;

use crate::workspace_root;

/// A node's ROS arguments from its `name:=value` parameters: `--ros-args -p a -p b …`.
pub fn ros_args<'a>(params: &[&'a str]) -> Vec<&'a str> {
    let mut args = vec!["--ros-args"];
    for p in params {
        args.extend(["-p", p]);
    }
    args
}

/// gait's and pd's parameters in the walking suite ([`Suite::spawn_walking_controllers`]),
/// `key:=value`. Lockstep waits as sim.sh's: each shorter than the one of the node waiting
/// for it (policy < gait < pd < fake_hw's lockstep_timeout_s), so a loaded machine's stall
/// slows the run down instead of changing it.
fn walking_params(model: &std::path::Path) -> [Vec<String>; 2] {
    let gait = vec!["expect_policy:=true".to_owned(), "action_wait_s:=0.5".into(), format!("standby_model_file:={}", model.display())];
    let pd = ["startup_mode:=walk", "startup_delay_s:=0.2", "stand_ramp_s:=0.5", "input_wait_s:=1.0", "use_sim_time:=true", "policy_timeout_s:=0.2"];
    [gait, pd.map(str::to_owned).to_vec()]
}

/// Where the node binaries are: `$L04_BIN_DIR`, else `target/release` (test.sh builds them).
pub fn bin_dir() -> PathBuf {
    std::env::var_os("L04_BIN_DIR").map(PathBuf::from).unwrap_or_else(|| workspace_root().join("target/release"))
}

pub fn binary(name: &str) -> PathBuf {
    let path = bin_dir().join(name);
    assert!(path.exists(), "{} is missing: build the nodes first (cargo build --release --workspace, as launch_scripts/test.sh does)", path.display());
    path
}

/// A domain id for this test: derived from its name and the process id, 1..=70 (the gateway
/// test's network side adds 30). ROS 2 keeps domains at or below 101 on Linux: above it the
/// participants' well-known ports fall in the kernel's ephemeral range (32768–60999), where
/// any socket bound to port 0 may hold them.
pub fn domain_for(test: &str) -> u16 {
    let mut h: u32 = std::process::id();
    for b in test.bytes() {
        h = h.wrapping_mul(31).wrapping_add(u32::from(b));
    }
    1 + (h % 70) as u16
}

pub struct Proc {
    pub name: String,
    child: Child,
    log: PathBuf,
}

pub struct Suite {
    pub domain: u16,
    pub dir: tempfile::TempDir,
    procs: Vec<Proc>,
    middleware: Middleware,
    /// On Zenoh: the suite's router (in this process), dropped with the suite.
    _router: Option<zenoh::Session>,
    /// A named network namespace the processes start in (`ip netns exec`), e.g. the robot's
    /// side of the LAN test.
    netns: Option<String>,
}

/// The middleware the tests run on: the test process's `RMW_IMPLEMENTATION`.
pub fn middleware() -> Middleware {
    Middleware::from_env().expect("RMW_IMPLEMENTATION")
}

/// The loopback endpoint of the Zenoh router of the suite on `domain`.
pub fn router_endpoint(domain: u16) -> String {
    format!("tcp/127.0.0.1:{}", 17_000 + domain)
}

/// `ZENOH_CONFIG_OVERRIDE` that points a session at the suite's router.
fn zenoh_override(domain: u16) -> String {
    format!("connect/endpoints=[\"{}\"]", router_endpoint(domain))
}

/// A context for a test's own node on `domain`: DDS, or Zenoh connected to the suite's router.
pub fn test_context(domain: u16, middleware: Middleware) -> Context {
    match middleware {
        // Loopback only, whatever RMW_IMPLEMENTATION says: a test pinned to DDS runs in the
        // Zenoh rerun too.
        Middleware::Dds => l04_ros::open_dds_context_on(domain, &[std::net::Ipv4Addr::LOCALHOST]).expect("DDS context"),
        Middleware::Zenoh => {
            let mut config = l04_ros::middleware::zenoh_config(&workspace_root().join("params"), l04_ros::middleware::ZenohRole::Session).expect("zenoh.yaml");
            config.insert_json5("connect/endpoints", &format!("[\"{}\"]", router_endpoint(domain))).expect("endpoint");
            Context::Zenoh(l04_ros::middleware::rmw_zenoh::ZenohContext::open(domain, config).expect("zenoh session"))
        }
    }
}

impl Suite {
    pub fn new(test: &str) -> Self {
        Self::on(test, middleware())
    }

    /// A suite on `middleware` whatever the environment says (the Zenoh interop tests).
    pub fn on(test: &str, middleware: Middleware) -> Self {
        let domain = domain_for(test);
        let router = (middleware == Middleware::Zenoh)
            .then(|| l04_ros::middleware::open_router(&workspace_root().join("params"), &[router_endpoint(domain)]).expect("zenoh router"));
        Self { domain, dir: tempfile::tempdir().expect("temp dir"), procs: Vec::new(), middleware, _router: router, netns: None }
    }

    /// A suite whose processes start in the network namespace `netns` (`ip netns exec` execs
    /// the node, so the child is the node itself). On Zenoh the test starts the router there
    /// (`l04 router --listen` [`router_endpoint`]), not in this process.
    pub fn in_netns(test: &str, netns: &str, middleware: Middleware) -> Self {
        let mut suite = Self::on(test, Middleware::Dds);
        suite.netns = Some(netns.to_owned());
        suite.middleware = middleware;
        suite
    }

    pub fn middleware(&self) -> Middleware {
        self.middleware
    }

    /// Starts `binary` with `args` (ROS arguments included) in the workspace root.
    pub fn spawn(&mut self, binary_name: &str, args: &[&str]) -> &mut Self {
        self.spawn_named(binary_name, binary_name, args)
    }

    /// [`spawn`](Self::spawn) under its own `name` (several processes of one binary, each
    /// killed, waited for and logged by its name).
    pub fn spawn_named(&mut self, name: &str, binary_name: &str, args: &[&str]) -> &mut Self {
        self.spawn_process(name, binary_name, args, true)
    }

    /// `l04 router ARGS` as a process of the suite (the LAN tests' router in the robot's
    /// namespace): on Zenoh without the sessions' override, which would make it dial itself.
    pub fn spawn_router(&mut self, args: &[&str]) -> &mut Self {
        self.spawn_process("l04", "l04", &[&["router"], args].concat(), false)
    }

    /// `session`: a node's session, pointed at the suite's router on Zenoh.
    fn spawn_process(&mut self, name: &str, binary_name: &str, args: &[&str], session: bool) -> &mut Self {
        let log = self.dir.path().join(format!("{name}-{}.log", self.procs.len()));
        let out = File::create(&log).expect("log file");
        let mut command = match &self.netns {
            Some(ns) => {
                let mut c = Command::new("ip");
                c.args(["netns", "exec", ns]).arg(binary(binary_name));
                c
            }
            None => Command::new(binary(binary_name)),
        };
        command.args(args).current_dir(workspace_root()).env("ROS_DOMAIN_ID", self.domain.to_string()).env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST");
        match self.middleware {
            Middleware::Dds => command.env_remove("RMW_IMPLEMENTATION").env_remove("ZENOH_CONFIG_OVERRIDE"),
            Middleware::Zenoh if session => {
                command.env("RMW_IMPLEMENTATION", l04_ros::middleware::RMW_ZENOH).env("ZENOH_CONFIG_OVERRIDE", zenoh_override(self.domain))
            }
            Middleware::Zenoh => command.env("RMW_IMPLEMENTATION", l04_ros::middleware::RMW_ZENOH).env_remove("ZENOH_CONFIG_OVERRIDE"),
        };
        let child = command
            .env("RUST_LOG", "info")
            .env("NO_COLOR", "1")
            .stdout(out.try_clone().expect("log file"))
            .stderr(out)
            .stdin(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| panic!("starting {binary_name}: {e}"));
        self.procs.push(Proc { name: name.to_owned(), child, log });
        self
    }

    /// The 1 kHz controllers as separate processes: bridge and gait with their params files,
    /// pd with `pd_args` (its `--ros-args`, if any).
    pub fn spawn_controllers(&mut self, pd_args: &[&str]) -> &mut Self {
        self.spawn("bridge", &[]).spawn("gait", &[]).spawn("pd", pd_args)
    }

    /// bridge (with `bridge_args`), gait expecting a policy, the policy with `model`, and pd
    /// going damping 0.2 s → stand 0.5 s → walk on sim time: the walking suite minus fake_hw.
    pub fn spawn_walking_controllers(&mut self, bridge_args: &[&str], model: &std::path::Path) -> &mut Self {
        let [gait, pd] = walking_params(model);
        let (gait, pd): (Vec<&str>, Vec<&str>) = (gait.iter().map(String::as_str).collect(), pd.iter().map(String::as_str).collect());
        self.spawn("bridge", bridge_args).spawn("gait", &ros_args(&gait)).spawn_policy(model).spawn("pd", &ros_args(&pd))
    }

    /// The policy node with `model`, its lockstep input wait as sim.sh's.
    pub fn spawn_policy(&mut self, model: &std::path::Path) -> &mut Self {
        let model_arg = format!("model_file:={}", model.display());
        self.spawn("policy", &["--ros-args", "-p", &model_arg, "-p", "input_wait_s:=0.25"])
    }

    fn find(&mut self, name: &str) -> &mut Proc {
        self.procs.iter_mut().find(|p| p.name == name).unwrap_or_else(|| panic!("{name} was not started"))
    }

    /// SIGKILL one process (a crash, as far as the others can tell).
    pub fn kill(&mut self, name: &str) {
        let p = self.find(name);
        let _ = p.child.kill();
        let _ = p.child.wait();
    }

    /// SIGTERM one process and wait for it (a clean stop).
    pub fn terminate(&mut self, name: &str, timeout: Duration) -> Option<ExitStatus> {
        let p = self.find(name);
        // SAFETY: plain kill(2) on a child we own.
        unsafe { libc::kill(p.child.id() as i32, libc::SIGTERM) };
        wait_timeout(&mut p.child, timeout)
    }

    /// Waits for a process to exit by itself.
    pub fn wait(&mut self, name: &str, timeout: Duration) -> Option<ExitStatus> {
        wait_timeout(&mut self.find(name).child, timeout)
    }

    /// Panics (with the logs) if any process but `except` has exited: a node that died early
    /// would otherwise leave fake_hw waiting for commands forever.
    pub fn assert_alive(&mut self, except: &str) {
        let mut dead = Vec::new();
        for p in &mut self.procs {
            if p.name != except
                && let Ok(Some(status)) = p.child.try_wait()
            {
                dead.push(format!("{} exited with {status}", p.name));
            }
        }
        assert!(dead.is_empty(), "{}\n{}", dead.join(", "), self.logs());
    }

    /// Waits until `name` has logged every one of `needles` (panics with the logs after
    /// `timeout`).
    pub fn wait_for_log(&self, name: &str, needles: &[&str], timeout: Duration) {
        let deadline = Instant::now() + timeout;
        loop {
            let log = self.log(name);
            if needles.iter().all(|n| log.contains(n)) {
                return;
            }
            assert!(Instant::now() < deadline, "{name} never logged {needles:?}\n{}", self.logs());
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// The process's output so far.
    pub fn log(&self, name: &str) -> String {
        self.procs.iter().filter(|p| p.name == name).map(|p| std::fs::read_to_string(&p.log).unwrap_or_default()).collect()
    }

    /// Every process's log tail, for a failure message (without RustDDS's own chatter, which
    /// can fill a whole tail with discovery warnings and their indented continuation lines).
    pub fn logs(&self) -> String {
        let mut s = String::new();
        for p in &self.procs {
            let text = std::fs::read_to_string(&p.log).unwrap_or_default();
            let tail: Vec<&str> = text.lines().rev().filter(|l| !l.contains(" rustdds::") && !l.starts_with(' ')).take(15).collect();
            s.push_str(&format!("--- {} ---\n", p.name));
            for line in tail.iter().rev() {
                s.push_str(line);
                s.push('\n');
            }
        }
        s
    }

    /// Every IP socket of the suite's running processes with the address it is bound to: each
    /// process's socket inodes (/proc/PID/fd) found in its network namespace's tables
    /// (/proc/PID/net/{udp,udp6,tcp,tcp6}).
    pub fn bound_sockets(&self) -> Vec<BoundSocket> {
        let mut found = Vec::new();
        for p in &self.procs {
            let pid = p.child.id();
            let Ok(fds) = std::fs::read_dir(format!("/proc/{pid}/fd")) else { continue };
            let inodes: std::collections::HashSet<String> = fds
                .filter_map(|fd| std::fs::read_link(fd.ok()?.path()).ok())
                .filter_map(|target| Some(target.to_str()?.strip_prefix("socket:[")?.strip_suffix(']')?.to_owned()))
                .collect();
            for protocol in ["udp", "udp6", "tcp", "tcp6"] {
                let table = std::fs::read_to_string(format!("/proc/{pid}/net/{protocol}")).unwrap_or_default();
                for row in table.lines().skip(1) {
                    let fields: Vec<&str> = row.split_whitespace().collect();
                    if let (Some(local), Some(inode)) = (fields.get(1), fields.get(9))
                        && inodes.contains(*inode)
                    {
                        let local = proc_net_address(local).unwrap_or_else(|| panic!("/proc/{pid}/net/{protocol}: {row}"));
                        found.push(BoundSocket { process: p.name.clone(), protocol, local });
                    }
                }
            }
        }
        found
    }

    pub fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    /// A copy of params/'s YAML files in the suite's directory, for a test to change one.
    pub fn params_copy(&self) -> PathBuf {
        let dir = self.path("params");
        std::fs::create_dir_all(&dir).expect("params copy");
        for entry in std::fs::read_dir(crate::params_dir()).expect("params/") {
            let path = entry.expect("params/ entry").path();
            if path.extension().is_some_and(|e| e == "yaml") {
                std::fs::copy(&path, dir.join(path.file_name().expect("a file"))).expect("copying a params file");
            }
        }
        dir
    }
}

fn wait_timeout(child: &mut Child, timeout: Duration) -> Option<ExitStatus> {
    let deadline = Instant::now() + timeout;
    loop {
        if let Ok(Some(status)) = child.try_wait() {
            return Some(status);
        }
        if Instant::now() >= deadline {
            return None;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

impl Drop for Suite {
    fn drop(&mut self) {
        if std::thread::panicking() {
            // A failed assertion: which processes were still running, and what each said
            // last (CI keeps only the test's output).
            for p in &mut self.procs {
                let state = match p.child.try_wait() {
                    Ok(Some(status)) => format!("exited with {status}"),
                    _ => "running".to_owned(),
                };
                eprintln!("suite on domain {}: {} (pid {}) {state}", self.domain, p.name, p.child.id());
            }
            eprintln!("{}", self.logs());
        }
        for p in &mut self.procs {
            // Only a child not yet reaped: a reaped one's pid may be another process's now.
            if matches!(p.child.try_wait(), Ok(None)) {
                // SAFETY: plain kill(2) on a child we own and have not reaped.
                unsafe { libc::kill(p.child.id() as i32, libc::SIGTERM) };
            }
        }
        for p in &mut self.procs {
            if wait_timeout(&mut p.child, Duration::from_secs(3)).is_none() {
                let _ = p.child.kill();
                let _ = p.child.wait();
            }
        }
    }
}

/// A socket of a suite process ([`Suite::bound_sockets`]).
#[derive(Debug)]
pub struct BoundSocket {
    pub process: String,
    pub protocol: &'static str,
    pub local: std::net::SocketAddr,
}

/// A /proc/net table's `ADDRESS:PORT` (hex; the address as the kernel's native-endian words).
fn proc_net_address(field: &str) -> Option<std::net::SocketAddr> {
    let (address, port) = field.split_once(':')?;
    let port = u16::from_str_radix(port, 16).ok()?;
    let words: Vec<u32> = (0..address.len() / 8).map(|i| u32::from_str_radix(address.get(8 * i..8 * i + 8)?, 16).ok()).collect::<Option<_>>()?;
    let bytes: Vec<u8> = words.iter().flat_map(|w| w.to_ne_bytes()).collect();
    let ip = match bytes.len() {
        4 => std::net::IpAddr::from(<[u8; 4]>::try_from(bytes).ok()?),
        16 => std::net::IpAddr::from(<[u8; 16]>::try_from(bytes).ok()?),
        _ => return None,
    };
    Some(std::net::SocketAddr::new(ip, port))
}

/// Sockets bound anywhere but loopback or DDS's multicast group (239.255.0.1), e.g. 0.0.0.0: a
/// datagram from the robot's LAN would reach them.
pub fn reachable_from_the_network(sockets: &[BoundSocket]) -> Vec<&BoundSocket> {
    let group = std::net::IpAddr::from([239, 255, 0, 1]);
    sockets.iter().filter(|s| !(s.local.ip().is_loopback() || s.local.ip() == group)).collect()
}

/// A ROS node inside the test that watches the suite.
pub struct Probe {
    pub shell: NodeShell,
    pub diagnostics: Subscription<DiagnosticArray>,
    /// Latest values of every diagnostic status, by status name.
    pub diag: BTreeMap<String, BTreeMap<String, String>>,
}

impl Probe {
    pub fn new(suite: &Suite) -> Self {
        Self::with_context(test_context(suite.domain, suite.middleware))
    }

    /// A probe on another DDS domain (the gateway's network side, DDS on either middleware).
    pub fn on_dds_domain(domain: u16) -> Self {
        Self::with_context(l04_ros::open_dds_context_on(domain, &[std::net::Ipv4Addr::LOCALHOST]).expect("DDS context"))
    }

    fn with_context(context: Context) -> Self {
        let mut shell = NodeShell::with_context(context, "probe", RosArgs::default()).expect("probe node");
        let diagnostics = shell.subscribe(&topics::DIAGNOSTICS).expect("diagnostics");
        Self { shell, diagnostics, diag: BTreeMap::new() }
    }

    /// A subscription to a suite topic with its QoS and a deep queue (a test drains it late).
    pub fn subscribe<M: RosMessage + 'static>(&mut self, topic: &Topic<M>) -> Subscription<M> {
        self.subscribe_named(topic.name, topic.qos.profile())
    }

    pub fn subscribe_named<M: RosMessage + 'static>(&mut self, name: &str, qos: QosProfile) -> Subscription<M> {
        self.shell.subscription(name, qos.history(ros2_client::qos::History::KeepLast { depth: 1000 })).expect("subscription")
    }

    /// Waits up to `timeout`, handing every poll wake-up to `f` until it returns true.
    pub fn spin_until(&mut self, timeout: Duration, mut f: impl FnMut(&mut Self) -> bool) -> bool {
        let deadline = Instant::now() + timeout;
        loop {
            self.drain_diagnostics();
            if f(self) {
                return true;
            }
            let now = Instant::now();
            if now >= deadline {
                return false;
            }
            self.shell.wait((deadline - now).min(Duration::from_millis(20)));
        }
    }

    /// Waits up to `timeout` until this probe has discovered a publisher on each of `topics`
    /// (those not yet discovered, if it times out).
    pub fn await_publishers(&mut self, topics: &[&str], timeout: Duration) -> Result<(), Vec<String>> {
        let missing = |p: &Self| -> Vec<String> { topics.iter().filter(|t| p.shell.publisher_count(t).unwrap_or(0) == 0).map(|t| t.to_string()).collect() };
        self.spin_until(timeout, |p| missing(p).is_empty());
        match missing(self) {
            m if m.is_empty() => Ok(()),
            m => Err(m),
        }
    }

    pub fn drain_diagnostics(&mut self) {
        for array in self.diagnostics.messages() {
            for status in array.status {
                let values = status.values.into_iter().map(|kv| (kv.key, kv.value)).collect::<BTreeMap<_, _>>();
                self.diag.insert(status.name, values);
            }
        }
    }

    /// A diagnostic value parsed as a number.
    pub fn diag_value(&self, status: &str, key: &str) -> Option<f64> {
        self.diag.get(status)?.get(key)?.parse().ok()
    }

    /// Calls a std_srvs/Trigger service (l04_ros's call, as `l04 mode` uses it).
    pub fn trigger(&mut self, service: &str, timeout: Duration) -> Option<TriggerResponse> {
        self.shell.call_trigger(service, timeout).expect("client")
    }
}

/// Reads a file the suite wrote (e.g. fake_hw's summary) as JSON.
pub fn read_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}
