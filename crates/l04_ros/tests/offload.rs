//! An offloaded outlet publishes every message, in order, over real DDS (two loopback
//! participants), and the sending thread allocates nothing once the pool has warmed up.

use std::net::Ipv4Addr;
use std::time::{Duration, Instant};

use l04_msgs::sensor_msgs::JointState;
use l04_ros::{NodeShell, Offload, Outlet, RosArgs, open_dds_context_on, qos};

#[global_allocator]
static ALLOC: l04_ros::alloc::Counting = l04_ros::alloc::Counting;

const POOL: usize = 16;

fn joint_state(k: u32) -> JointState {
    let mut m = JointState::default();
    m.header.stamp = l04_ros::stamp(f64::from(k) * 1e-3);
    m.header.frame_id = "base".into();
    m.name = (0..16).map(|j| format!("joint_{j}")).collect();
    m.position = vec![f64::from(k); 16];
    m.velocity = vec![0.5; 16];
    m.effort = vec![-0.5; 16];
    m
}

/// Deep enough that a loaded machine's reader loses nothing: what is tested is the outlet.
fn qos() -> ros2_client::QosProfile {
    qos::control().history(ros2_client::qos::History::KeepLast { depth: 2000 })
}

/// What one run of `total` sends through an outlet with a pool of `pool` saw: the messages
/// received (their numbers), the sender's allocations after the warm-up, the pool waits.
struct Run {
    received: Vec<u32>,
    allocations: u64,
    waits: u64,
}

fn send_through_offload(domain: u16, pool: usize, total: u32, period: Duration) -> Run {
    let context = move || open_dds_context_on(domain, &[Ipv4Addr::LOCALHOST]).unwrap();
    let (subscribed_tx, subscribed) = std::sync::mpsc::channel();
    let receiver = std::thread::spawn(move || {
        let mut shell = NodeShell::with_context(context(), "receiver", RosArgs::default()).unwrap();
        let sub = shell.subscription::<JointState>("offload_test", qos()).unwrap();
        subscribed_tx.send(()).unwrap();
        let mut received = Vec::new();
        let deadline = Instant::now() + Duration::from_secs(30);
        while received.len() < total as usize && Instant::now() < deadline {
            shell.wait(Duration::from_millis(20));
            received.extend(sub.messages().map(|m| m.position[0] as u32));
        }
        received
    });
    subscribed.recv().unwrap();
    let mut sender = NodeShell::with_context(context(), "sender", RosArgs::default()).unwrap();
    let publisher = sender.publisher::<JointState>("offload_test", qos()).unwrap();
    // Discovery first: samples before the match would not reach the reader.
    let deadline = Instant::now() + Duration::from_secs(10);
    while sender.subscription_count(&publisher) == 0 {
        assert!(Instant::now() < deadline, "the reader was never matched");
        std::thread::sleep(Duration::from_millis(10));
    }
    let offload = Offload::start().unwrap();
    let outlet = Outlet::offloaded(publisher, &offload, pool);
    // One message per slot fills the pool's messages to their sizes: the warm-up.
    let mut message = joint_state(0);
    let warm_up = 2 * pool as u32;
    let mut allocations = 0;
    for k in 0..total {
        // The caller's own message changes in place, as the runtimes' do.
        message.header.stamp = l04_ros::stamp(f64::from(k) * 1e-3);
        message.position.fill(f64::from(k));
        let before = l04_ros::alloc::thread_allocations();
        outlet.send(&message);
        if k >= warm_up {
            allocations += l04_ros::alloc::thread_allocations() - before;
        }
        std::thread::sleep(period);
    }
    let waits = outlet.pool_waits();
    // Dropping the worker publishes what is still queued.
    drop(outlet);
    drop(offload);
    Run { received: receiver.join().unwrap(), allocations, waits }
}

#[test]
fn an_offloaded_outlet_sends_every_message_in_order_without_allocating_on_the_caller() {
    // At 1 kHz, as the chain sends.
    let run = send_through_offload(202, POOL, 1000, Duration::from_millis(1));
    assert_eq!(run.allocations, 0, "allocations on the sending thread after the warm-up");
    assert_eq!(run.received, (0..1000).collect::<Vec<_>>(), "every message, in order");
}

#[test]
fn with_the_pool_used_up_the_sender_waits_and_nothing_is_lost() {
    // One slot, back to back: the sender must wait for the worker, and still every message
    // arrives in order.
    let run = send_through_offload(203, 1, 300, Duration::ZERO);
    assert!(run.waits > 0, "300 back-to-back sends through one slot never waited");
    assert_eq!(run.received, (0..300).collect::<Vec<_>>(), "every message, in order");
}
