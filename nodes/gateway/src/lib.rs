//! # gateway — what the network may reach on the robot
//!
//! The suite runs with `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`: its 1 kHz topics, its
//! parameters and its services never leave the onboard computer. The gateway is the one
//! node with a second, network-facing participant, on its own domain (`remote_domain_id`,
//! the laptop's `ROS_DOMAIN_ID`) and interfaces. It offers there, and only there:
//! - `/cmd_vel` in: refused if not finite, clamped to `cmd_vel_max` (the remote limits,
//!   within the policy's own), forwarded to the robot's `/cmd_vel`;
//! - `/l04/damp`, `/l04/estop` always (a remote may always make the robot safer), and
//!   `/l04/stand`, `/l04/walk` only if allowed, forwarded to pd with its answer;
//! - telemetry out: `/l04/mode`, `/diagnostics`, `/gait/state`, and `/joint_states`,
//!   `/imu/data` decimated to `telemetry_hz`.
//!
//! Nothing else crosses: no joint targets or efforts, no hardware topics, no parameters.

use std::net::Ipv4Addr;
use std::time::{Duration, Instant};

use l04_msgs::geometry_msgs::Twist;
use l04_ros::topics;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// `params/gateway.yaml`.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct GatewayParams {
    /// The network side's domain (the laptop's ROS_DOMAIN_ID); must differ from the robot's.
    pub remote_domain_id: u16,
    /// The IPv4 address of the robot's interface the network side binds (one; empty: all).
    pub remote_interfaces: Vec<String>,
    /// Remote /cmd_vel limits: |vx| m/s, |vy| m/s, |wz| rad/s.
    pub cmd_vel_max: [f64; 3],
    pub allow_stand: bool,
    pub allow_walk: bool,
    /// A forwarded service call pd does not answer within this time fails.
    pub service_timeout_s: f64,
    /// Rate of the decimated /joint_states and /imu/data on the network side.
    pub telemetry_hz: f64,
}

#[derive(Debug, Error, PartialEq)]
#[error("gateway parameter `{key}`: {problem}")]
pub struct GatewayParamError {
    pub key: &'static str,
    pub problem: String,
}

impl l04_params::NodeParams for GatewayParams {
    /// The checks that need no running context (the robot's own domain is checked at start).
    fn problems(&self, _: &l04_params::Params) -> Vec<l04_params::Problem> {
        // 233 is no domain: no remote domain can equal it, so only the values are checked here.
        self.validate(233).err().map(|e| l04_params::Problem::new(e.key, e.problem)).into_iter().collect()
    }
}

impl GatewayParams {
    /// Checks the values; returns the parsed interface addresses.
    pub fn validate(&self, robot_domain_id: u16) -> Result<Vec<Ipv4Addr>, GatewayParamError> {
        let bad = |key, problem: String| Err::<Vec<Ipv4Addr>, _>(GatewayParamError { key, problem });
        if self.remote_domain_id == robot_domain_id {
            return bad("remote_domain_id", format!("{} is the robot's own domain: the network side must be a different one", self.remote_domain_id));
        }
        if self.remote_domain_id > 232 {
            return bad("remote_domain_id", format!("{} is not a domain id (0-232)", self.remote_domain_id));
        }
        if !self.cmd_vel_max.iter().all(|v| v.is_finite() && *v >= 0.0) {
            return bad("cmd_vel_max", format!("{:?}: must be finite and >= 0", self.cmd_vel_max));
        }
        for (key, v) in [("service_timeout_s", self.service_timeout_s), ("telemetry_hz", self.telemetry_hz)] {
            if !(v.is_finite() && v > 0.0) {
                return bad(key, format!("must be finite and > 0, got {v}"));
            }
        }
        if self.remote_interfaces.len() > 1 {
            // The patched RustDDS binds a participant's sockets to its one network; with several
            // it would bind 0.0.0.0 and take datagrams from every interface, unlisted ones too.
            return bad(
                "remote_interfaces",
                format!("{:?}: one address (the sockets bind it) or [] for all; several would bind 0.0.0.0", self.remote_interfaces),
            );
        }
        self.remote_interfaces
            .iter()
            .map(|s| s.parse::<Ipv4Addr>().map_err(|_| GatewayParamError { key: "remote_interfaces", problem: format!("`{s}` is not an IPv4 address") }))
            .collect()
    }

    /// The mode services the network side serves.
    pub fn remote_services(&self) -> Vec<RemoteService> {
        [RemoteService::Damp, RemoteService::Estop]
            .into_iter()
            .chain(self.allow_stand.then_some(RemoteService::Stand))
            .chain(self.allow_walk.then_some(RemoteService::Walk))
            .collect()
    }
}

/// A pd mode service a remote may call.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RemoteService {
    Stand,
    Walk,
    Damp,
    Estop,
}

impl RemoteService {
    /// The service as pd serves it (relative: in the node's namespace).
    pub fn service(self) -> &'static str {
        self.topic().name
    }

    /// The service in the root namespace, for messages.
    pub fn ros_name(self) -> String {
        self.topic().ros_name()
    }

    fn topic(self) -> topics::Service {
        match self {
            Self::Stand => topics::STAND,
            Self::Walk => topics::WALK,
            Self::Damp => topics::DAMP,
            Self::Estop => topics::ESTOP,
        }
    }
}

/// A remote `/cmd_vel` as it is forwarded: each axis clamped to `max` (the remote limits),
/// `None` (refused) if any value is not finite.
pub fn limit_command(twist: &Twist, max: [f64; 3]) -> Option<Twist> {
    let v = [twist.linear.x, twist.linear.y, twist.angular.z];
    let [vx, vy, wz] = l04_math::clamp_velocity_command(v, max.map(|m| -m), max)?;
    let mut limited = Twist::default();
    (limited.linear.x, limited.linear.y, limited.angular.z) = (vx, vy, wz);
    Some(limited)
}

/// What a remote caller of a mode service is told.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Answer {
    pub success: bool,
    pub message: String,
}

impl Answer {
    /// The failure a remote request gets when it cannot be sent to pd.
    pub fn pd_unreachable(error: &dyn std::fmt::Debug) -> Self {
        Self { success: false, message: format!("gateway: pd not reachable ({error:?})") }
    }
}

/// One forwarded mode service: which remote request waits for which request to pd, and until
/// when. `Id` is the middleware's request id (plain numbers in the tests).
#[derive(Debug)]
pub struct Forwarding<Id> {
    pub which: RemoteService,
    timeout: Duration,
    /// (remote request, request to pd, deadline).
    pending: Vec<(Id, Id, Instant)>,
}

impl<Id: Copy + PartialEq> Forwarding<Id> {
    pub fn new(which: RemoteService, timeout: Duration) -> Self {
        Self { which, timeout, pending: Vec::new() }
    }

    /// The remote request `remote` went to pd as `to_pd` at `now`.
    pub fn forwarded(&mut self, remote: Id, to_pd: Id, now: Instant) {
        self.pending.push((remote, to_pd, now + self.timeout));
    }

    /// pd answered `to_pd`: the remote request that answer is for, if it still waits.
    pub fn answered(&mut self, to_pd: Id) -> Option<Id> {
        let i = self.pending.iter().position(|(_, id, _)| *id == to_pd)?;
        Some(self.pending.swap_remove(i).0)
    }

    /// The remote requests pd did not answer in time by `now`, with the failure they get.
    pub fn expired(&mut self, now: Instant) -> Vec<(Id, Answer)> {
        let (late, waiting): (Vec<_>, Vec<_>) = self.pending.drain(..).partition(|(_, _, deadline)| now >= *deadline);
        self.pending = waiting;
        let message = format!("gateway: pd did not answer {} within {:?}", self.which.ros_name(), self.timeout);
        late.into_iter().map(|(remote, _, _)| (remote, Answer { success: false, message: message.clone() })).collect()
    }
}

/// Passes one sample per `1 / rate` of stamp time (a 1 kHz topic → `rate` Hz).
#[derive(Clone, Debug)]
pub struct Decimator {
    period_s: f64,
    last_s: Option<f64>,
}

impl Decimator {
    pub fn new(rate_hz: f64) -> Self {
        Self { period_s: 1.0 / rate_hz, last_s: None }
    }

    /// Whether the sample stamped `stamp_s` goes out. Half a tick of slack, so that 1 kHz
    /// stamps at 50 Hz pass every 20th, not every 21st; a stamp that jumps back restarts.
    pub fn due(&mut self, stamp_s: f64) -> bool {
        let due = self.last_s.is_none_or(|last| stamp_s - last >= self.period_s - 5e-4 || stamp_s < last);
        if due {
            self.last_s = Some(stamp_s);
        }
        due
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> GatewayParams {
        GatewayParams {
            remote_domain_id: 42,
            remote_interfaces: vec!["127.0.0.1".into()],
            cmd_vel_max: [0.3, 0.2, 0.5],
            allow_stand: true,
            allow_walk: false,
            service_timeout_s: 2.0,
            telemetry_hz: 50.0,
        }
    }

    #[test]
    fn damp_and_estop_are_always_served_stand_and_walk_only_if_allowed() {
        assert_eq!(params().remote_services(), vec![RemoteService::Damp, RemoteService::Estop, RemoteService::Stand]);
        let none = GatewayParams { allow_stand: false, ..params() };
        assert_eq!(none.remote_services(), vec![RemoteService::Damp, RemoteService::Estop]);
    }

    #[test]
    fn the_network_side_may_not_be_the_robot_s_domain() {
        assert_eq!(params().validate(0).unwrap(), vec![Ipv4Addr::LOCALHOST]);
        assert_eq!(params().validate(42).unwrap_err().key, "remote_domain_id");
        let bad_ip = GatewayParams { remote_interfaces: vec!["wlan0".into()], ..params() };
        assert!(bad_ip.validate(0).unwrap_err().problem.contains("wlan0"));
        let two = GatewayParams { remote_interfaces: vec!["10.0.0.2".into(), "192.168.1.20".into()], ..params() };
        assert_eq!(two.validate(0).unwrap_err().key, "remote_interfaces", "two addresses would bind every interface");
        assert_eq!(GatewayParams { remote_interfaces: vec![], ..params() }.validate(0).unwrap(), Vec::<Ipv4Addr>::new(), "[]: all, as the user asked");
        let nan = GatewayParams { cmd_vel_max: [f64::NAN, 0.0, 0.0], ..params() };
        assert_eq!(nan.validate(0).unwrap_err().key, "cmd_vel_max");
    }

    #[test]
    fn a_1_khz_stream_comes_out_at_the_telemetry_rate() {
        let mut d = Decimator::new(50.0);
        let passed = (0..1000).filter(|k| d.due(*k as f64 * 1e-3)).count();
        assert_eq!(passed, 50);
        // A restarted stream (stamps back at 0) passes at once.
        assert!(d.due(0.0));
    }
    #[test]
    fn a_remote_command_is_clamped_to_the_remote_limits_and_a_non_finite_one_refused() {
        let mut fast = Twist::default();
        (fast.linear.x, fast.linear.y, fast.angular.z) = (2.0, -1.0, 0.1);
        let limited = limit_command(&fast, params().cmd_vel_max).unwrap();
        assert_eq!([limited.linear.x, limited.linear.y, limited.angular.z], [0.3, -0.2, 0.1]);
        let mut nan = Twist::default();
        nan.angular.z = f64::NAN;
        assert_eq!(limit_command(&nan, params().cmd_vel_max), None);
    }

    #[test]
    fn a_forwarded_call_gets_pd_s_answer_or_fails_at_its_deadline() {
        let t0 = Instant::now();
        let mut f = Forwarding::new(RemoteService::Stand, Duration::from_secs(2));
        f.forwarded(1, 101, t0);
        f.forwarded(2, 102, t0 + Duration::from_secs(1));
        assert_eq!(f.answered(102), Some(2));
        assert_eq!(f.answered(102), None, "answered once");
        assert_eq!(f.answered(999), None, "not ours");
        assert!(f.expired(t0 + Duration::from_millis(1999)).is_empty());
        let late = f.expired(t0 + Duration::from_secs(2));
        assert_eq!(late.len(), 1);
        assert_eq!(late[0].0, 1);
        assert!(!late[0].1.success && late[0].1.message.contains("/l04/stand"), "{:?}", late[0].1);
        assert_eq!(f.answered(101), None, "an expired call is not answered again");
    }
}
