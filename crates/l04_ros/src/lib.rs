//! # l04_ros — the runtime shell of the L04 nodes
//!
//! Everything a node binary needs around its pure logic type, and nothing more:
//! [`RosArgs`] (`--ros-args` as ROS 2 users type them), [`NodeShell`] (a ROS 2 node on a
//! loopback-only DDS participant unless `ROS_AUTOMATIC_DISCOVERY_RANGE` opens it, or on Zenoh
//! when `RMW_IMPLEMENTATION=rmw_zenoh_cpp`: [`middleware`]: its DDS and Zenoh backends behind one set of types; one poll,
//! SIGINT/SIGTERM), the [`qos`] presets, [`LoopStats`]/[`Diagnostics`] for `/diagnostics`,
//! the absolute-deadline [`Ticker`], [`topics`] (the suite's topic and service table), [`raw`] (topics as CDR bytes: the recorder and bag
//! play), and [`node_main`]/[`setup`]: the start and the end every node binary shares
//! (flags, logging, params, exit code and error text).

pub mod alloc;
pub mod args;
pub mod convert;
pub mod error;
pub mod middleware;
pub mod names;
pub mod node;
pub mod offload;
pub mod params;
pub mod qos;
pub mod realtime;
pub mod shell;
pub mod stats;
pub mod ticker;
pub mod topics;

/// Topics as CDR bytes (the recorder, bag play): [`middleware::raw`].
pub use middleware::raw;

pub use args::{ArgsError, RosArgs};
pub use error::{ShellError, ZenohError};
pub use middleware::{
    Client, Context, DiscoveryRange, EndpointErrors, Endpoints, Messages, Middleware, PublishError, Publisher, RequestId, Server, Subscription, TakeError,
    domain_id_from_env, open_context, open_context_in, open_dds_context_on,
};
pub use node::{CommonArgs, NodeError, Setup, node_main, setup};
pub use offload::{Offload, Outlet, Refill};
pub use params::{Declared, ParamUpdates};
pub use realtime::{RealtimeParams, RealtimeReport};
pub use shell::{NodeShell, QUIET_MIDDLEWARE, init_logging, log_filter};
pub use stats::{Diagnostics, LatencyHistogram, Level, LoopStats, LoopSummary};
pub use ticker::Ticker;

/// Stamp of a tick for messages.
pub fn stamp(time_s: f64) -> l04_msgs::builtin_interfaces::Time {
    l04_msgs::builtin_interfaces::Time::from_secs_f64(time_s)
}

/// The tick slot of a hardware stamp, `round(stamp · hardware_hz)`. The canonical topics are
/// standard `sensor_msgs/JointState`, which has no tick counter; every node derives the same
/// slot from the same stamp (in simulation the stamp of tick k is exactly k ms).
pub fn tick_slot(stamp: &l04_msgs::builtin_interfaces::Time, hardware_hz: u32) -> u64 {
    let hz = u64::from(hardware_hz);
    // Integer arithmetic: exact for any stamp, no float rounding at slot boundaries.
    let ns = u64::try_from(stamp.sec).unwrap_or(0) * 1_000_000_000 + u64::from(stamp.nanosec);
    (ns * hz + 500_000_000) / 1_000_000_000
}

#[cfg(test)]
mod layering {
    use std::path::Path;

    /// The crate's modules from the bottom up: each uses only the modules before it, so
    /// there is no import cycle (the shell and the middleware using each other, say). Inside
    /// the crate, code names a module path (`crate::middleware::Publisher`), not a re-export.
    const LAYERS: &[&str] =
        &["error", "names", "qos", "topics", "alloc", "args", "convert", "params", "ticker", "realtime", "middleware", "offload", "stats", "shell", "node"];

    #[test]
    fn each_module_uses_only_the_layers_below_it() {
        let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
        let mut files = 0;
        for entry in walk(&src) {
            let relative = entry.strip_prefix(&src).unwrap().to_string_lossy().into_owned();
            if relative == "lib.rs" {
                continue;
            }
            let module = relative.trim_end_matches(".rs").split('/').next().unwrap().to_owned();
            let layer = LAYERS.iter().position(|m| *m == module).unwrap_or_else(|| panic!("{relative}: not in LAYERS"));
            let text = std::fs::read_to_string(&entry).unwrap();
            // Code only: doc links may point anywhere; tests may use anything.
            let code: String = text.split("#[cfg(test)]").next().unwrap().lines().filter(|l| !l.trim_start().starts_with("//")).collect::<Vec<_>>().join("\n");
            for (at, _) in code.match_indices("crate::") {
                let used: String = code[at + 7..].chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '_').collect();
                if used == module {
                    continue;
                }
                let below = LAYERS[..layer].contains(&used.as_str());
                assert!(below, "{relative} uses crate::{used}: only {:?} are below {module}", &LAYERS[..layer]);
            }
            files += 1;
        }
        assert!(files >= LAYERS.len(), "{files} files");
    }

    fn walk(dir: &Path) -> Vec<std::path::PathBuf> {
        let mut out = Vec::new();
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                out.extend(walk(&path));
            } else if path.extension().is_some_and(|e| e == "rs") {
                out.push(path);
            }
        }
        out
    }
}
