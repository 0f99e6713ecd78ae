//! gateway: the robot's door to the network (see the library docs for what crosses).
//! Robot side (ROS_DOMAIN_ID, loopback unless ROS_AUTOMATIC_DISCOVERY_RANGE opens it):
//! subscribes `joint_states`, `imu/data`, `gait/state`, `l04/mode`, `/diagnostics`;
//! publishes `cmd_vel`; calls pd's mode services. Network side (`remote_domain_id` on
//! `remote_interfaces`): the limited mirror of those. Parameters: params/gateway.yaml.

use std::time::{Duration, Instant};

use clap::Parser;
use l04_gateway::{Answer, Decimator, Forwarding, GatewayParams, limit_command};
use l04_msgs::std_srvs::{TriggerRequest, TriggerResponse};
use l04_ros::{Client, RequestId, Server};
use l04_ros::{CommonArgs, NodeError, NodeShell, RosArgs, Setup, qos, topics};

#[derive(Parser, Debug)]
#[command(name = "gateway", version)]
struct Cli {
    #[command(flatten)]
    common: CommonArgs,
}

fn main() -> std::process::ExitCode {
    l04_ros::node_main(run)
}

/// One remote mode service: the network-side server, the robot-side client to pd, and the
/// calls between them.
struct Door {
    server: Server<TriggerRequest, TriggerResponse>,
    client: Client<TriggerRequest, TriggerResponse>,
    calls: Forwarding<RequestId>,
}

fn run(argv: Vec<String>, ros: RosArgs) -> Result<(), NodeError> {
    let cli = Cli::try_parse_from(argv)?;
    let Setup { config: cfg, ros, .. } = l04_ros::setup::<GatewayParams>("gateway", "gateway.yaml", &cli.common, ros)?;
    let robot_domain = l04_ros::domain_id_from_env()?;
    let interfaces = cfg.validate(robot_domain).map_err(NodeError::node)?;
    let declared = l04_ros::Declared::read_only(l04_ros::params::flatten(&cfg));
    let (mut robot, _read_only) = NodeShell::with_parameters("gateway", ros.clone(), declared)?;
    let remote_args = RosArgs { namespace: ros.namespace.clone(), remaps: ros.remaps.clone(), ..RosArgs::default() };
    // No parameter services or /rosout on the network side: its offer is the table in docs/network.md.
    let mut remote = NodeShell::closed(l04_ros::open_dds_context_on(cfg.remote_domain_id, &interfaces)?, "gateway", remote_args)?;

    let js_in = robot.subscribe(&topics::JOINT_STATES)?;
    let imu_in = robot.subscribe(&topics::IMU_DATA)?;
    let gait_in = robot.subscribe(&topics::GAIT_STATE)?;
    let mode_in = robot.subscribe(&topics::MODE)?;
    let diag_in = robot.subscribe(&topics::DIAGNOSTICS)?;
    let cmd_out = robot.advertise(&topics::CMD_VEL)?;
    // The decimated telemetry: published with the slow streams' preset (qos::default), which
    // the network side keeps whatever the robot's own 1 kHz preset becomes.
    let js_out = remote.publisher(topics::JOINT_STATES.name, qos::default())?;
    let imu_out = remote.publisher(topics::IMU_DATA.name, qos::default())?;
    let gait_out = remote.publisher(topics::GAIT_STATE.name, qos::default())?;
    let mode_out = remote.advertise(&topics::MODE)?;
    let diag_out = remote.advertise(&topics::DIAGNOSTICS)?;
    let cmd_in = remote.subscribe(&topics::CMD_VEL)?;
    let timeout = Duration::from_secs_f64(cfg.service_timeout_s);
    let mut doors = Vec::new();
    for which in cfg.remote_services() {
        doors.push(Door {
            server: remote.server(which.service(), "std_srvs", "Trigger")?,
            client: robot.client(which.service(), "std_srvs", "Trigger")?,
            calls: Forwarding::new(which, timeout),
        });
    }
    let (mut js_rate, mut imu_rate) = (Decimator::new(cfg.telemetry_hz), Decimator::new(cfg.telemetry_hz));
    let (mut forwarded, mut refused) = (0u64, 0u64);
    tracing::info!(
        remote_domain = cfg.remote_domain_id,
        interfaces = ?cfg.remote_interfaces,
        services = ?doors.iter().map(|d| d.calls.which.ros_name()).collect::<Vec<_>>(),
        "gateway up"
    );

    while robot.running() {
        // The robot side's 1 kHz states wake the loop; 5 ms bounds a remote command's wait.
        robot.wait(Duration::from_millis(5));
        for m in js_in.messages() {
            if js_rate.due(m.header.stamp.as_secs_f64()) {
                js_out.send(m);
            }
        }
        for m in imu_in.messages() {
            if imu_rate.due(m.header.stamp.as_secs_f64()) {
                imu_out.send(m);
            }
        }
        for m in gait_in.messages() {
            gait_out.send(m);
        }
        for m in mode_in.messages() {
            mode_out.send(m);
        }
        for m in diag_in.messages() {
            diag_out.send(m);
        }
        for twist in cmd_in.messages() {
            match limit_command(&twist, cfg.cmd_vel_max) {
                Some(limited) => {
                    if [limited.linear.x, limited.linear.y, limited.angular.z] != [twist.linear.x, twist.linear.y, twist.angular.z] {
                        tracing::debug!("remote cmd_vel {twist:?} limited to {limited:?}");
                    }
                    forwarded += u64::from(cmd_out.publish(limited).is_ok());
                }
                None => {
                    refused += 1;
                    tracing::warn!("remote cmd_vel {twist:?} refused: not finite");
                }
            }
        }
        for door in &mut doors {
            while let Ok(Some((remote_id, _))) = door.server.receive_request() {
                match door.client.send_request(TriggerRequest::default()) {
                    Ok(to_pd) => door.calls.forwarded(remote_id, to_pd, Instant::now()),
                    Err(e) => answer(&door.server, remote_id, Answer::pd_unreachable(&e)),
                }
                tracing::info!("remote {} call forwarded", door.calls.which.ros_name());
            }
            while let Ok(Some((to_pd, response))) = door.client.receive_response() {
                if let Some(remote_id) = door.calls.answered(to_pd) {
                    answer(&door.server, remote_id, Answer { success: response.success, message: response.message });
                }
            }
            for (remote_id, failure) in door.calls.expired(Instant::now()) {
                answer(&door.server, remote_id, failure);
            }
        }
        // The network side is never waited on: drain its poll's readiness so it cannot fill.
        remote.wait(Duration::ZERO);
    }
    tracing::info!(forwarded, refused, "gateway stopped");
    Ok(())
}

fn answer(server: &Server<TriggerRequest, TriggerResponse>, id: RequestId, answer: Answer) {
    if let Err(e) = server.send_response(id, TriggerResponse { success: answer.success, message: answer.message }) {
        tracing::warn!("remote response not sent: {e:?}");
    }
}
