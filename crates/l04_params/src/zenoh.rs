//! `params/zenoh.yaml`: where the nodes' Zenoh sessions connect and where the router listens,
//! used when `RMW_IMPLEMENTATION=rmw_zenoh_cpp` picks Zenoh instead of DDS.

use std::path::Path;

use serde::Deserialize;

use crate::{ParamsError, Problem, read_ros_params};

/// The file name inside a params directory.
pub const ZENOH_FILE: &str = "zenoh.yaml";

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ZenohParams {
    pub session: SessionParams,
    pub router: RouterParams,
}

/// A node's session (peer mode, as rmw_zenoh's): the router it connects to for discovery and
/// where it listens for the direct peer-to-peer links the router's gossip sets up.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SessionParams {
    pub connect: Vec<String>,
    pub listen: Vec<String>,
}

/// The router (`l04 router`): discovery for the nodes on the robot, and the door a laptop
/// connects to.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RouterParams {
    pub listen: Vec<String>,
    /// What a session reaching the router over another interface than loopback may do.
    #[serde(default)]
    pub lan: LanAccess,
}

/// The router's door to the LAN (a laptop on the robot's Wi-Fi, once `listen` has that
/// address): over `interfaces` only `/cmd_vel` in, the damp and e-stop services (stand and
/// walk if allowed), the graph, and `/l04/mode`, `/diagnostics` and `/gait/state` out;
/// everything else is denied. No interfaces: no access control (a loopback-only router).
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LanAccess {
    pub interfaces: Vec<String>,
    #[serde(default)]
    pub allow_stand: bool,
    #[serde(default)]
    pub allow_walk: bool,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ZenohFile {
    zenoh: ZenohParams,
}

impl ZenohParams {
    /// Reads and checks `<dir>/zenoh.yaml`.
    pub fn load(dir: &Path) -> Result<Self, ParamsError> {
        let path = dir.join(ZENOH_FILE);
        let params = read_ros_params::<ZenohFile>(&path)?.zenoh;
        let mut problems = Vec::new();
        let lists = [
            ("zenoh.session.connect", &params.session.connect),
            ("zenoh.session.listen", &params.session.listen),
            ("zenoh.router.listen", &params.router.listen),
        ];
        for (key, endpoints) in lists {
            for (i, endpoint) in endpoints.iter().enumerate() {
                if let Err(problem) = check_endpoint(endpoint) {
                    problems.push(Problem::new(format!("{key}[{i}]"), problem));
                }
            }
        }
        for (i, interface) in params.router.lan.interfaces.iter().enumerate() {
            if interface.is_empty() || interface == "lo" {
                problems.push(Problem::new(
                    format!("zenoh.router.lan.interfaces[{i}]"),
                    format!("`{interface}`: name the LAN interface (e.g. wlan0); loopback is always allowed"),
                ));
            }
        }
        if params.router.listen.is_empty() {
            problems.push(Problem::new("zenoh.router.listen", "the router must listen somewhere"));
        }
        if problems.is_empty() { Ok(params) } else { Err(ParamsError::Invalid { path, problems }) }
    }
}

/// `tcp/<host>:<port>`: the only transport this build carries (one TCP link per peer pair).
fn check_endpoint(endpoint: &str) -> Result<(), String> {
    let Some(address) = endpoint.strip_prefix("tcp/") else {
        return Err(format!("`{endpoint}` is not a tcp/<host>:<port> endpoint (this build carries TCP only)"));
    };
    match address.rsplit_once(':') {
        Some((host, port)) if !host.is_empty() && port.parse::<u16>().is_ok() => Ok(()),
        _ => Err(format!("`{endpoint}`: expected tcp/<host>:<port> with a port 0-65535")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(text: &str) -> tempfile::TempDir {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join(ZENOH_FILE), text).unwrap();
        dir
    }

    #[test]
    fn the_shipped_file_is_loopback_only() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../params");
        let params = ZenohParams::load(&dir).unwrap();
        let all = params.session.connect.iter().chain(&params.session.listen).chain(&params.router.listen);
        for endpoint in all {
            assert!(endpoint.starts_with("tcp/127.0.0.1:"), "{endpoint}");
        }
    }

    #[test]
    fn a_bad_endpoint_is_named_by_key() {
        let dir = write(
            "/**:\n  ros__parameters:\n    zenoh:\n      session: {connect: [\"udp/127.0.0.1:7447\"], listen: [\"tcp/127.0.0.1:x\"]}\n      router: {listen: []}\n",
        );
        let err = ZenohParams::load(dir.path()).unwrap_err();
        let keys = err.keys();
        assert_eq!(keys, ["zenoh.session.connect[0]", "zenoh.session.listen[0]", "zenoh.router.listen"], "{err}");
    }

    #[test]
    fn the_lan_door_names_a_lan_interface_not_loopback() {
        let dir = write(
            "/**:\n  ros__parameters:\n    zenoh:\n      session: {connect: [\"tcp/127.0.0.1:7447\"], listen: [\"tcp/127.0.0.1:0\"]}\n      router: {listen: [\"tcp/127.0.0.1:7447\"], lan: {interfaces: [wlan0, lo, \"\"]}}\n",
        );
        let err = ZenohParams::load(dir.path()).unwrap_err();
        assert_eq!(err.keys(), ["zenoh.router.lan.interfaces[1]", "zenoh.router.lan.interfaces[2]"], "{err}");
    }
}
