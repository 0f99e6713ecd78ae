//! The robot on a LAN: two network namespaces joined by a veth pair and nothing else (robot
//! 10.99.0.1, laptop 10.99.0.2), the suite on the robot's side. From the laptop, a datagram to
//! any port a robot process listens on must be refused, but for the gateway's network side,
//! and a standard ROS 2 node there sees the gateway's offer only (issue 25, docs/network.md).
//! Needs root for `ip netns`; without it the test says so and checks nothing.

use std::process::Command;
use std::time::Duration;

use l04_msgs::geometry_msgs::Twist;
use l04_tests::launch::Suite;

const ROBOT_IP: &str = "10.99.0.1";

/// Two named network namespaces and the veth pair between them; deleted on drop.
struct Lan {
    robot: String,
    laptop: String,
}

fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip").args(args).output().map_err(|e| format!("ip: {e}"))?;
    out.status.success().then_some(()).ok_or_else(|| format!("ip {}: {}", args.join(" "), String::from_utf8_lossy(&out.stderr).trim()))
}

impl Lan {
    fn new() -> Result<Self, String> {
        let pid = std::process::id();
        let lan = Self { robot: format!("l04r{pid}"), laptop: format!("l04l{pid}") };
        let (veth_robot, veth_laptop) = (format!("l04vr{pid}"), format!("l04vl{pid}"));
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

impl Drop for Lan {
    fn drop(&mut self) {
        // Deleting a namespace deletes its end of the veth pair, and so the pair.
        let _ = ip(&["netns", "del", &self.robot]);
        let _ = ip(&["netns", "del", &self.laptop]);
    }
}

#[test]
fn from_the_lan_only_the_gateway_is_reachable_and_it_offers_its_set_alone() {
    let lan = match Lan::new() {
        Ok(lan) => lan,
        Err(e) => {
            eprintln!("note: no LAN test here (network namespaces need root): {e}");
            return;
        }
    };
    let mut suite = Suite::in_netns("lan", &lan.robot);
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
    let stdout = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(stdout.lines().last().unwrap_or("")).unwrap_or_else(|e| panic!("laptop peer ({e}): {stdout}{}", String::from_utf8_lossy(&out.stderr)))
}
