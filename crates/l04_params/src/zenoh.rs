//! `params/zenoh.yaml`: where the nodes' Zenoh sessions connect and where the router listens,
//! used when `RMW_IMPLEMENTATION=rmw_zenoh_cpp` picks Zenoh instead of DDS.

use std::net::IpAddr;
use std::path::{Path, PathBuf};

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
    /// Mutual TLS on the LAN: without it any host on the LAN may open a session.
    #[serde(default)]
    pub tls: Option<LanTls>,
}

/// The LAN door's mutual TLS (`launch_scripts/make_certs.sh` writes the files): the router
/// proves itself with `certificate` and takes only laptops whose certificate `root_ca`
/// signed; the access rules then apply to TLS links from the LAN alone, and only to the
/// `clients` named (their certificates' common names; empty: any the CA signed).
/// Relative paths are relative to the params directory.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LanTls {
    pub root_ca: PathBuf,
    pub certificate: PathBuf,
    pub private_key: PathBuf,
    #[serde(default)]
    pub clients: Vec<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ZenohFile {
    zenoh: ZenohParams,
}

impl ZenohParams {
    /// Reads and checks `<dir>/zenoh.yaml`.
    pub fn load(dir: &Path) -> Result<Self, ParamsError> {
        Self::load_with_router_listen(dir, &[])
    }

    /// [`ZenohParams::load`], the router listening on `listen` instead of the file's
    /// `router.listen` unless it is empty (`l04 router --listen`), checked alike.
    pub fn load_with_router_listen(dir: &Path, listen: &[String]) -> Result<Self, ParamsError> {
        let path = dir.join(ZENOH_FILE);
        let mut params = read_ros_params::<ZenohFile>(&path)?.zenoh;
        if !listen.is_empty() {
            params.router.listen = listen.to_vec();
        }
        let mut problems = Vec::new();
        // The nodes' sessions stay on loopback: plain TCP.
        for (key, endpoints) in [("zenoh.session.connect", &params.session.connect), ("zenoh.session.listen", &params.session.listen)] {
            for (i, endpoint) in endpoints.iter().enumerate() {
                match check_endpoint(endpoint) {
                    Ok(("tcp", _)) => {}
                    Ok(_) => {
                        problems.push(Problem::new(format!("{key}[{i}]"), format!("`{endpoint}`: a node's session is tcp/ (the router's door may be tls/)")))
                    }
                    Err(problem) => problems.push(Problem::new(format!("{key}[{i}]"), problem)),
                }
            }
        }
        if let Some(tls) = &mut params.router.lan.tls {
            for (key, file) in [("root_ca", &mut tls.root_ca), ("certificate", &mut tls.certificate), ("private_key", &mut tls.private_key)] {
                *file = dir.join(&*file);
                if !file.is_file() {
                    problems.push(Problem::new(
                        format!("zenoh.router.lan.tls.{key}"),
                        format!("{}: no such file (launch_scripts/make_certs.sh writes them)", file.display()),
                    ));
                }
            }
            if params.router.lan.interfaces.is_empty() {
                problems.push(Problem::new("zenoh.router.lan.tls", "TLS for the LAN door needs the LAN interfaces named (router.lan.interfaces)"));
            }
        }
        problems.extend(check_router_listen(&params.router));
        for (i, interface) in params.router.lan.interfaces.iter().enumerate() {
            if interface.is_empty() || interface == "lo" {
                problems.push(Problem::new(
                    format!("zenoh.router.lan.interfaces[{i}]"),
                    format!("`{interface}`: name the LAN interface (e.g. wlan0); loopback is always allowed"),
                ));
            }
        }
        if problems.is_empty() { Ok(params) } else { Err(ParamsError::Invalid { path, problems }) }
    }
}

/// `tcp/<host>:<port>` or `tls/<host>:<port>`: the transports this build carries (one link
/// per peer pair); the protocol and host on success.
fn check_endpoint(endpoint: &str) -> Result<(&str, &str), String> {
    let Some((protocol, address)) = endpoint.split_once('/').filter(|(p, _)| ["tcp", "tls"].contains(p)) else {
        return Err(format!("`{endpoint}` is not a tcp/<host>:<port> or tls/<host>:<port> endpoint (this build carries TCP and TLS only)"));
    };
    match address.rsplit_once(':') {
        Some((host, port)) if !host.is_empty() && port.parse::<u16>().is_ok() => Ok((protocol, host)),
        _ => Err(format!("`{endpoint}`: expected {protocol}/<host>:<port> with a port 0-65535")),
    }
}

/// The router listens somewhere; TLS endpoints only with `lan.tls` (their certificate), and
/// with `lan.tls` no plain TCP off loopback (the access rules would let it in for nothing, and
/// a laptop would not know why).
fn check_router_listen(router: &RouterParams) -> Vec<Problem> {
    let mut problems = Vec::new();
    if router.listen.is_empty() {
        problems.push(Problem::new("zenoh.router.listen", "the router must listen somewhere"));
    }
    for (i, endpoint) in router.listen.iter().enumerate() {
        let key = format!("zenoh.router.listen[{i}]");
        match (check_endpoint(endpoint), &router.lan.tls) {
            (Err(problem), _) => problems.push(Problem::new(key, problem)),
            (Ok(("tls", _)), None) => problems.push(Problem::new(key, format!("`{endpoint}`: a TLS endpoint needs router.lan.tls (its certificate)"))),
            (Ok(("tcp", host)), Some(_)) if !host.parse::<IpAddr>().is_ok_and(|ip| ip.is_loopback()) => {
                problems.push(Problem::new(key, format!("`{endpoint}`: with router.lan.tls the LAN door is tls/, plain TCP only on loopback")))
            }
            _ => {}
        }
    }
    problems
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

    const SESSION: &str = "/**:\n  ros__parameters:\n    zenoh:\n      session: {connect: [\"tcp/127.0.0.1:7447\"], listen: [\"tcp/127.0.0.1:0\"]}\n";

    #[test]
    fn a_tls_door_needs_its_certificate_and_leaves_no_plain_tcp_on_the_lan() {
        let without = write(&format!("{SESSION}      router: {{listen: [\"tls/10.0.0.2:7448\"], lan: {{interfaces: [wlan0]}}}}\n"));
        assert_eq!(ZenohParams::load(without.path()).unwrap_err().keys(), ["zenoh.router.listen[0]"]);
        let tls = "tls: {root_ca: certs/ca.pem, certificate: certs/router.pem, private_key: /nowhere/router.key, clients: [laptop]}";
        let dir = write(&format!(
            "{SESSION}      router: {{listen: [\"tcp/127.0.0.1:7447\", \"tcp/10.0.0.2:7447\", \"tls/10.0.0.2:7448\"], lan: {{interfaces: [wlan0], {tls}}}}}\n"
        ));
        std::fs::create_dir(dir.path().join("certs")).unwrap();
        for file in ["ca.pem", "router.pem"] {
            std::fs::write(dir.path().join("certs").join(file), "").unwrap();
        }
        let err = ZenohParams::load(dir.path()).unwrap_err();
        assert_eq!(err.keys(), ["zenoh.router.lan.tls.private_key", "zenoh.router.listen[1]"], "{err}");
        // Relative paths are the params directory's; the command line's door is checked alike.
        let listen = ["tcp/127.0.0.1:7447".to_owned(), "tls/10.0.0.2:7448".to_owned()];
        std::fs::write(
            dir.path().join(ZENOH_FILE),
            format!("{SESSION}      router: {{listen: [\"tcp/10.0.0.2:7447\"], lan: {{interfaces: [wlan0], {}}}}}\n", tls.replace("/nowhere", "certs")),
        )
        .unwrap();
        std::fs::write(dir.path().join("certs/router.key"), "").unwrap();
        let params = ZenohParams::load_with_router_listen(dir.path(), &listen).unwrap();
        let tls = params.router.lan.tls.unwrap();
        assert_eq!((tls.root_ca, tls.clients), (dir.path().join("certs/ca.pem"), vec!["laptop".to_owned()]));
        assert_eq!(ZenohParams::load(dir.path()).unwrap_err().keys(), ["zenoh.router.listen[0]"]);
    }
}
