//! The robot on a LAN: two network namespaces joined by a veth pair and nothing else (robot
//! 10.99.0.1, laptop 10.99.0.2), the suite on the robot's side. From the laptop, a datagram to
//! any port a robot process listens on must be refused, but for the gateway's network side,
//! and a standard ROS 2 node there sees the gateway's offer only; over Zenoh the router's door
//! lets /cmd_vel in and low-rate telemetry out, with mutual TLS for the named laptop only
//! (issue 25, docs/network.md, docs/zenoh.md).
//! Needs root for `ip netns`; without it the test says so and checks nothing.

use std::process::Command;
use std::time::Duration;

use l04_msgs::geometry_msgs::Twist;
use l04_ros::Middleware;
use l04_tests::launch::{Suite, router_endpoint};

const ROBOT_IP: &str = "10.99.0.1";

/// Two named network namespaces and the veth pair between them; deleted on drop.
struct Lan {
    robot: String,
    laptop: String,
    /// The robot's end of the veth pair: its LAN interface.
    veth_robot: String,
}

fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip").args(args).output().map_err(|e| format!("ip: {e}"))?;
    out.status.success().then_some(()).ok_or_else(|| format!("ip {}: {}", args.join(" "), String::from_utf8_lossy(&out.stderr).trim()))
}

impl Lan {
    /// `tag`: this test's letter (the tests of this file run at once, in one process).
    fn new(tag: char) -> Result<Self, String> {
        let pid = std::process::id();
        let lan = Self { robot: format!("l04r{tag}{pid}"), laptop: format!("l04l{tag}{pid}"), veth_robot: format!("l04r{tag}{pid}") };
        let (veth_robot, veth_laptop) = (lan.veth_robot.clone(), format!("l04l{tag}{pid}"));
        ip(&["netns", "add", &lan.robot])?;
        ip(&["netns", "add", &lan.laptop])?;
        ip(&["link", "add", &veth_robot, "type", "veth", "peer", "name", &veth_laptop])?;
        ip(&["link", "set", &veth_robot, "netns", &lan.robot])?;
        ip(&["link", "set", &veth_laptop, "netns", &lan.laptop])?;
        for (ns, dev, addr) in [(&lan.robot, &veth_robot, "10.99.0.1/24"), (&lan.laptop, &veth_laptop, "10.99.0.2/24")] {
            ip(&["-n", ns, "addr", "add", addr, "dev", dev])?;
            ip(&["-n", ns, "link", "set", dev, "up"])?;
            ip(&["-n", ns, "link", "set", "lo", "up"])?;
        }
        // Every refusal answered: the kernel otherwise sends ~6 port-unreachables a second
        // to one peer, and the rest would read as taken.
        let ratelimit = Command::new("ip").args(["netns", "exec", &lan.robot, "sh", "-c", "echo 0 > /proc/sys/net/ipv4/icmp_ratelimit"]).status();
        ratelimit.map_err(|e| e.to_string())?.success().then_some(lan).ok_or_else(|| "icmp_ratelimit".into())
    }
}

impl Lan {
    /// [`Lan::new`], or None with a note saying why this machine has no LAN test.
    fn or_note(tag: char) -> Option<Self> {
        Self::new(tag).map_err(|e| eprintln!("note: no LAN test here (network namespaces need root): {e}")).ok()
    }
}

impl Drop for Lan {
    fn drop(&mut self) {
        // Deleting a namespace deletes its end of the veth pair, and so the pair.
        let _ = ip(&["netns", "del", &self.robot]);
        let _ = ip(&["netns", "del", &self.laptop]);
    }
}

#[test]
fn from_the_lan_only_the_gateway_is_reachable_and_it_offers_its_set_alone() {
    let Some(lan) = Lan::or_note('d') else { return };
    let mut suite = Suite::in_netns("lan", &lan.robot, Middleware::Dds);
    let remote_domain = format!("remote_domain_id:={}", suite.domain + 30);
    let remote_interfaces = format!("remote_interfaces:=[{ROBOT_IP}]");
    suite
        .spawn("fake_hw", &["--ros-args", "-p", "pacing:=realtime", "-p", "fixed_base:=true", "-p", "duration_s:=60.0"])
        .spawn_controllers(&[])
        .spawn("gateway", &["--ros-args", "-p", &remote_domain, "-p", &remote_interfaces]);
    // The robot side's witness of what the laptop's commands became.
    let bag = suite.path("bag");
    suite.spawn("recorder", &["-o", bag.to_str().unwrap(), "--ros-args", "-p", "topics:=[/cmd_vel]"]);
    for node in ["fake_hw", "bridge", "gait", "pd", "gateway"] {
        suite.wait_for_log(node, &[&format!("{node} up")], Duration::from_secs(30));
    }
    let sockets = suite.bound_sockets();
    let robot_ip: std::net::IpAddr = ROBOT_IP.parse().unwrap();
    // The door: the gateway's network participant, on its remote_interfaces address.
    let (door, inside): (Vec<_>, Vec<_>) = sockets.iter().filter(|s| s.protocol == "udp").partition(|s| s.local.ip() == robot_ip);
    assert!(!door.is_empty() && door.iter().all(|s| s.process == "gateway"), "on {ROBOT_IP}: {door:?}");
    let mut ports: Vec<u16> = sockets.iter().map(|s| s.local.port()).collect();
    ports.sort_unstable();
    ports.dedup();

    let probe = l04_tests::workspace_root().join("tests/udp_probe.py");
    let mut command = Command::new("ip");
    command.args(["netns", "exec", &lan.laptop, "python3"]).arg(&probe).arg(ROBOT_IP).args(ports.iter().map(u16::to_string));
    let out = command.output().expect("running the probe");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let report: serde_json::Value =
        serde_json::from_str(stdout.trim()).unwrap_or_else(|e| panic!("probe ({e}): {stdout}{}", String::from_utf8_lossy(&out.stderr)));
    println!("from the laptop, per port: {report}");
    let verdict = |port: u16| report[port.to_string()].as_str().unwrap_or("missing").to_owned();
    // The gateway's unicast sockets take it (and so show the probe can tell)...
    for s in &door {
        assert_eq!(verdict(s.local.port()), "taken", "the gateway's {s:?}");
    }
    // ...and no other socket does: not the internal nodes' (on 127.0.0.1 and the DDS group
    // address), not the gateway's robot-side participant.
    let door_ports: Vec<u16> = door.iter().map(|s| s.local.port()).collect();
    for s in inside.iter().filter(|s| !door_ports.contains(&s.local.port())) {
        assert_eq!(verdict(s.local.port()), "refused", "reachable from the LAN: {s:?}");
    }

    // A standard ROS 2 node on the laptop with the robot as its static peer: on the robot's
    // domain it sees nothing; on the gateway's it sees the gateway's offer and nothing more,
    // and e-stops the robot through it.
    let inside = laptop_peer(&lan, suite.domain, "look");
    assert_eq!(inside, serde_json::json!({"nodes": [], "topics": [], "services": []}), "the robot's own domain from the LAN\n{}", suite.logs());
    let door = laptop_peer(&lan, suite.domain + 30, "estop");
    assert_eq!(door["nodes"], serde_json::json!(["gateway"]), "{door}");
    // docs/network.md's table; /clock is ros2-client's own subscription (ROS time), of which
    // the gateway reads nothing.
    let offer = ["/cmd_vel", "/l04/mode", "/diagnostics", "/gait/state", "/joint_states", "/imu/data", "/clock"];
    let topics: Vec<&str> = door["topics"].as_array().unwrap().iter().filter_map(|t| t.as_str()).collect();
    assert!(topics.contains(&"/cmd_vel") && topics.iter().all(|t| offer.contains(t)), "network-side topics: {topics:?}");
    assert_eq!(door["services"], serde_json::json!(["/l04/damp", "/l04/estop", "/l04/stand", "/l04/walk"]), "no parameter services: {door}");
    assert_eq!(door["estop"]["success"], true, "{door}\n{}", suite.logs());
    // Its (1.0, −1.0, −2.0) reached the robot clamped to gateway.yaml's cmd_vel_max.
    suite.terminate("recorder", Duration::from_secs(10)).expect("the recorder stops on SIGTERM");
    let reader = l04_bag::BagReader::open(&bag).unwrap_or_else(|e| panic!("{}: {e}\n{}", bag.display(), suite.logs()));
    let commands: Vec<Twist> = reader.messages().expect("messages").map(|m| m.expect("message").decode().expect("a Twist")).collect();
    println!("{} laptop commands recorded on the robot's /cmd_vel", commands.len());
    assert!(!commands.is_empty(), "no /cmd_vel from the laptop reached the robot\n{}", suite.logs());
    for t in &commands {
        assert_eq!((t.linear.x, t.linear.y, t.angular.z), (0.3, -0.2, -0.5), "{t:?}");
    }
}

/// tests/lan_peer.py on the laptop's side: what an rclpy node on `domain` sees (and does).
fn laptop_peer(lan: &Lan, domain: u16, action: &str) -> serde_json::Value {
    let script = l04_tests::workspace_root().join("tests/lan_peer.py");
    let out = Command::new("ip")
        .args(["netns", "exec", &lan.laptop])
        .arg(l04_tests::peer_python())
        .arg(&script)
        .args([&domain.to_string(), action])
        .env_remove("RMW_IMPLEMENTATION")
        .output()
        .expect("running the laptop's peer");
    json_line(&out, "laptop peer")
}

/// The robot's side on Zenoh in `lan`'s robot namespace: params/ with the veth as zenoh.yaml's
/// LAN interface (and `tls`, a line for router.lan), the router on loopback and on the door
/// (`<protocol>/10.99.0.1:<port>`), fake_hw on the rig and the controllers.
struct ZenohRobot {
    suite: Suite,
    local: String,
    door: String,
}

impl ZenohRobot {
    fn start(lan: &Lan, test: &str, allow_stand: bool, tls: Option<&str>) -> Self {
        let mut suite = Suite::in_netns(test, &lan.robot, Middleware::Zenoh);
        let params = suite.params_copy();
        let zenoh_yaml = params.join("zenoh.yaml");
        let text = std::fs::read_to_string(&zenoh_yaml).unwrap();
        assert!(text.contains("interfaces: []") && text.contains("allow_walk: false\n"), "zenoh.yaml has no router.lan");
        let mut text = text.replacen("interfaces: []", &format!("interfaces: [{}]", lan.veth_robot), 1);
        text = text.replacen("allow_stand: false", &format!("allow_stand: {allow_stand}"), 1);
        if let Some(tls) = tls {
            text = text.replacen("allow_walk: false\n", &format!("allow_walk: false\n          tls: {tls}\n"), 1);
        }
        std::fs::write(&zenoh_yaml, text).unwrap();
        let local = router_endpoint(suite.domain);
        let port = local.rsplit_once(':').unwrap().1.to_owned();
        let door = format!("{}/{ROBOT_IP}:{port}", if tls.is_some() { "tls" } else { "tcp" });
        suite.spawn_router(&["--params", params.to_str().unwrap(), "--listen", &local, "--listen", &door]);
        suite.wait_for_log("l04", &["the router's LAN door"], Duration::from_secs(30));
        suite.spawn("fake_hw", &["--ros-args", "-p", "pacing:=realtime", "-p", "fixed_base:=true", "-p", "duration_s:=60.0"]).spawn_controllers(&[]);
        for node in ["fake_hw", "bridge", "gait", "pd"] {
            suite.wait_for_log(node, &[&format!("{node} up")], Duration::from_secs(30));
        }
        Self { suite, local, door }
    }

    /// tests/lan_zenoh_peer.py in namespace `ns` with `args`.
    fn peer(&self, ns: &str, args: &[&str]) -> Command {
        let mut command = Command::new("ip");
        command.args(["netns", "exec", ns]).arg(l04_tests::peer_python()).arg(l04_tests::workspace_root().join("tests/lan_zenoh_peer.py")).args(args);
        command
    }

    /// The witness on the robot's loopback, counting the laptop's samples for `seconds`.
    fn witness(&self, lan: &Lan, seconds: u32) -> std::process::Child {
        let domain = self.suite.domain.to_string();
        let child = self.peer(&lan.robot, &["witness", &self.local, &domain, &seconds.to_string()]).stdout(std::process::Stdio::piped()).spawn();
        let child = child.expect("the robot side's witness");
        std::thread::sleep(Duration::from_secs(2));
        child
    }

    /// A laptop session through the door (`tls`: its CA, certificate and key); its JSON line.
    fn laptop(&self, lan: &Lan, endpoint: &str, tls: &[&str]) -> serde_json::Value {
        let domain = self.suite.domain.to_string();
        let out = self.peer(&lan.laptop, &[&["laptop", endpoint, &domain], tls].concat()).output().expect("the laptop's session");
        json_line(&out, "laptop")
    }
}

fn json_line(out: &std::process::Output, who: &str) -> serde_json::Value {
    let stdout = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(stdout.lines().last().unwrap_or("")).unwrap_or_else(|e| panic!("{who} ({e}): {stdout}{}", String::from_utf8_lossy(&out.stderr)))
}

/// What a laptop that got in must see: its /cmd_vel on the robot, its joint targets not, the
/// low-rate telemetry but no 1 kHz topic; its e-stop answered, its stand only if offered.
fn assert_let_in(laptop: &serde_json::Value, witness: &serde_json::Value, stand_offered: bool, logs: impl std::fmt::Display) {
    assert_eq!(laptop["calls"]["l04/estop"]["success"], true, "the laptop's e-stop through the door: {laptop}\n{logs}");
    assert_eq!(laptop["calls"]["l04/stand"].get("success").is_some(), stand_offered, "stand answered only with allow_stand: {laptop}");
    assert_eq!(witness["cmd_vel"], 20, "the laptop's /cmd_vel puts on the robot side: {witness}\n{logs}");
    assert!(witness.get("joint_targets").is_none(), "a laptop's joint targets reached the robot: {witness}");
    assert!(laptop["diagnostics"].as_u64().unwrap_or(0) > 0 && laptop["gait/state"].as_u64().unwrap_or(0) > 0, "no telemetry on the LAN: {laptop}");
    assert!(laptop.get("joint_states").is_none() && laptop.get("joint_targets").is_none(), "1 kHz topics left the robot: {laptop}");
}

#[test]
fn over_zenoh_the_routers_lan_door_lets_cmd_vel_in_and_keeps_the_rest_inside() {
    let Some(lan) = Lan::or_note('z') else { return };
    let robot = ZenohRobot::start(&lan, "lan-zenoh", true, None);
    let witness = robot.witness(&lan, 8);
    let laptop = robot.laptop(&lan, &robot.door, &[]);
    let witness = json_line(&witness.wait_with_output().expect("the witness"), "witness");
    println!("laptop got (the robot's samples): {laptop}; the robot got (the laptop's): {witness}");
    assert_let_in(&laptop, &witness, true, robot.suite.logs());
}

#[test]
fn with_mutual_tls_the_door_takes_only_the_named_laptops_certificate() {
    let Some(lan) = Lan::or_note('t') else { return };
    let make_certs = l04_tests::workspace_root().join("launch_scripts/make_certs.sh");
    let certs = |dir: &std::path::Path, clients: &[&str]| {
        let status = Command::new(&make_certs).arg(dir).arg(ROBOT_IP).args(clients).status().expect("make_certs.sh");
        assert!(status.success(), "make_certs.sh {}", dir.display());
    };
    let dir = tempfile::tempdir().unwrap();
    let (ours, foreign) = (dir.path().join("robot"), dir.path().join("foreign"));
    certs(&ours, &["laptop", "intruder"]);
    certs(&foreign, &["laptop"]);
    let tls = format!("{{root_ca: {0}/ca.pem, certificate: {0}/router.pem, private_key: {0}/router.key, clients: [laptop]}}", ours.display());
    let robot = ZenohRobot::start(&lan, "lan-tls", false, Some(&tls));
    let files = |dir: &std::path::Path, name: &str| ["ca.pem", &format!("{name}.pem"), &format!("{name}.key")].map(|f| dir.join(f).display().to_string());
    let witness = robot.witness(&lan, 18);
    let plain = robot.laptop(&lan, &robot.door.replacen("tls/", "tcp/", 1), &[]);
    // Trusting the robot's CA, but with a certificate another CA signed: the router refuses it.
    let [ca, _, _] = files(&ours, "laptop");
    let [_, cert, key] = files(&foreign, "laptop");
    let stranger = robot.laptop(&lan, &robot.door, &[&ca, &cert, &key]);
    let [ca, cert, key] = files(&ours, "intruder");
    let intruder = robot.laptop(&lan, &robot.door, &[&ca, &cert, &key]);
    let [ca, cert, key] = files(&ours, "laptop");
    let laptop = robot.laptop(&lan, &robot.door, &[&ca, &cert, &key]);
    let witness = json_line(&witness.wait_with_output().expect("the witness"), "witness");
    println!("plain TCP: {plain}; another CA's laptop: {stranger}; our CA's intruder: {intruder}; laptop: {laptop}; the robot got: {witness}");
    assert!(plain.get("refused").is_some(), "a plain TCP session through the TLS door: {plain}");
    assert!(stranger.get("refused").is_some(), "a certificate another CA signed got in: {stranger}");
    let nothing = serde_json::json!({"calls": {"l04/stand": "no answer", "l04/estop": "no answer"}});
    assert_eq!(intruder, nothing, "a certificate the door does not name saw or reached the robot: {intruder}");
    // The witness counts every laptop's marked samples: exactly the named laptop's 20.
    assert_let_in(&laptop, &witness, false, robot.suite.logs());
    // The router's log says whom it refused and whom it lets in for nothing.
    let router = robot.suite.log("l04");
    for said in ["received corrupt message", "invalid peer certificate", "did not match any configured ACL subject"] {
        assert!(router.contains(said), "the router's log does not say `{said}`:\n{router}");
    }
    assert!(!router.contains(" ERROR "), "refusing laptops is no error of the router's:\n{router}");
}
