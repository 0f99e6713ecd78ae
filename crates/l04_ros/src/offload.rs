//! Observer publishes off the 1 kHz thread, without allocating on it.
//!
//! The composed chain publishes five observer topics every tick after the motor command.
//! [`Publisher::publish`] takes the message by value (ros2-client), so each publish is a
//! clone (a `JointState` is ~20 allocations with its names) and RustDDS serialises into a
//! fresh buffer. [`Outlet::send`] on an offloaded outlet instead copies the message into a
//! pooled one ([`Refill`]: vectors and strings keep their capacity, so nothing allocates once
//! the pool has seen the message's sizes) and hands it to one worker thread that publishes it.
//! Per topic the order is kept and nothing is dropped: with the pool used up (the worker more
//! than `capacity` messages behind) the loop waits for a free slot and counts the wait
//! ([`Outlet::pool_waits`]).

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, sync_channel};
use std::sync::{Arc, Mutex};
use std::thread::{JoinHandle, Thread};
use std::time::Duration;

use l04_msgs::RosMessage;
use l04_msgs::l04_msgs::{GaitState, JointEfforts, JointTargets, MotorCommand, MotorState};
use l04_msgs::rosgraph_msgs::Clock;
use l04_msgs::sensor_msgs::{Imu, JointState};
use l04_msgs::std_msgs::Header;

use crate::middleware::Publisher;

/// Pool of a 1 kHz observer topic: the worker may fall this many ticks behind.
pub const OBSERVER_POOL: usize = 64;

/// Becomes a copy of `from`, reusing its own allocations (derived `Clone::clone_from`
/// allocates afresh; `Vec` and `String` reuse capacity).
pub trait Refill {
    fn refill(&mut self, from: &Self);
}

impl Refill for Header {
    fn refill(&mut self, from: &Self) {
        self.stamp = from.stamp;
        self.frame_id.clone_from(&from.frame_id);
    }
}

impl Refill for JointState {
    fn refill(&mut self, from: &Self) {
        self.header.refill(&from.header);
        self.name.clone_from(&from.name);
        self.position.clone_from(&from.position);
        self.velocity.clone_from(&from.velocity);
        self.effort.clone_from(&from.effort);
    }
}

impl Refill for Imu {
    fn refill(&mut self, from: &Self) {
        self.header.refill(&from.header);
        self.orientation = from.orientation;
        self.orientation_covariance = from.orientation_covariance;
        self.angular_velocity = from.angular_velocity;
        self.angular_velocity_covariance = from.angular_velocity_covariance;
        self.linear_acceleration = from.linear_acceleration;
        self.linear_acceleration_covariance = from.linear_acceleration_covariance;
    }
}

impl Refill for JointTargets {
    fn refill(&mut self, from: &Self) {
        self.header.refill(&from.header);
        self.tick = from.tick;
        self.position.clone_from(&from.position);
    }
}

impl Refill for JointEfforts {
    fn refill(&mut self, from: &Self) {
        self.header.refill(&from.header);
        self.tick = from.tick;
        self.mode = from.mode;
        self.effort.clone_from(&from.effort);
        self.position.clone_from(&from.position);
        self.kp.clone_from(&from.kp);
        self.kd.clone_from(&from.kd);
    }
}

impl Refill for MotorState {
    fn refill(&mut self, from: &Self) {
        self.header.refill(&from.header);
        self.tick = from.tick;
        self.position.clone_from(&from.position);
        self.velocity.clone_from(&from.velocity);
        self.effort.clone_from(&from.effort);
    }
}

impl Refill for MotorCommand {
    fn refill(&mut self, from: &Self) {
        self.header.refill(&from.header);
        self.tick = from.tick;
        self.effort.clone_from(&from.effort);
        self.position.clone_from(&from.position);
        self.kp.clone_from(&from.kp);
        self.kd.clone_from(&from.kd);
    }
}

impl Refill for Clock {
    fn refill(&mut self, from: &Self) {
        self.clock = from.clock;
    }
}

impl Refill for GaitState {
    fn refill(&mut self, from: &Self) {
        self.header.refill(&from.header);
        self.tick = from.tick;
        self.mode = from.mode;
        self.phase = from.phase;
        self.feedforward = from.feedforward;
        self.feedforward_joints.clone_from(&from.feedforward_joints);
        self.residual = from.residual;
        self.residual_tick = from.residual_tick;
    }
}

/// One topic's queue as the worker sees it.
trait Pump: Send {
    /// Publishes what is queued; whether there was anything.
    fn pump(&mut self) -> bool;
}

struct TopicPump<M: RosMessage> {
    publisher: Publisher<M>,
    ready: Receiver<Box<M>>,
    free: SyncSender<Box<M>>,
}

impl<M: RosMessage + Clone + Send> Pump for TopicPump<M> {
    fn pump(&mut self) -> bool {
        let mut any = false;
        while let Ok(message) = self.ready.try_recv() {
            // The clone that `publish` needs is made here, on the worker.
            self.publisher.send(M::clone(&message));
            // As many slots as the channel holds: never full.
            let _returned = self.free.try_send(message);
            any = true;
        }
        any
    }
}

struct Shared {
    pumps: Mutex<Vec<Box<dyn Pump>>>,
    stop: AtomicBool,
}

/// The worker thread that publishes every offloaded outlet's messages; joined on drop
/// after publishing what is still queued.
pub struct Offload {
    shared: Arc<Shared>,
    worker: Option<JoinHandle<()>>,
}

/// How long the worker sleeps when nothing is queued and no one wakes it.
const IDLE_PARK: Duration = Duration::from_millis(10);

impl Offload {
    pub fn start() -> std::io::Result<Self> {
        let shared = Arc::new(Shared { pumps: Mutex::new(Vec::new()), stop: AtomicBool::new(false) });
        let worker_shared = shared.clone();
        let worker = std::thread::Builder::new().name("l04-offload".into()).spawn(move || {
            let pump_all = || worker_shared.pumps.lock().unwrap_or_else(|e| e.into_inner()).iter_mut().fold(false, |any, p| p.pump() | any);
            loop {
                if !pump_all() {
                    if worker_shared.stop.load(Ordering::Acquire) {
                        // Whatever was queued before the stop is out: the last pass found none.
                        break;
                    }
                    std::thread::park_timeout(IDLE_PARK);
                }
            }
        })?;
        Ok(Self { shared, worker: Some(worker) })
    }

    fn thread(&self) -> Thread {
        self.worker.as_ref().expect("joined only on drop").thread().clone()
    }
}

impl Drop for Offload {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Release);
        if let Some(worker) = self.worker.take() {
            worker.thread().unpark();
            if worker.join().is_err() {
                tracing::error!("the offload worker panicked");
            }
        }
    }
}

struct OffloadedTopic<M> {
    ready: SyncSender<Box<M>>,
    free: Receiver<Box<M>>,
    worker: Thread,
    shared: Arc<Shared>,
    waits: AtomicU64,
}

enum OutletInner<M: RosMessage> {
    Direct(Publisher<M>),
    Offloaded(OffloadedTopic<M>),
}

/// A publisher for a topic that is sent every tick from a reused message: directly, or
/// through an [`Offload`] worker.
pub struct Outlet<M: RosMessage>(OutletInner<M>);

impl<M: RosMessage + Refill + Clone + Default + Send + 'static> Outlet<M> {
    /// Publishes on `publisher` from the calling thread ([`Publisher::send`]).
    pub fn direct(publisher: Publisher<M>) -> Self {
        Self(OutletInner::Direct(publisher))
    }

    /// Publishes on `publisher` from `offload`'s worker, through a pool of `capacity`
    /// messages.
    pub fn offloaded(publisher: Publisher<M>, offload: &Offload, capacity: usize) -> Self {
        let capacity = capacity.max(1);
        let (ready_tx, ready_rx) = sync_channel(capacity);
        let (free_tx, free_rx) = sync_channel(capacity);
        for _ in 0..capacity {
            free_tx.try_send(Box::default()).expect("room for every slot");
        }
        let pump = TopicPump { publisher, ready: ready_rx, free: free_tx };
        offload.shared.pumps.lock().unwrap_or_else(|e| e.into_inner()).push(Box::new(pump));
        Self(OutletInner::Offloaded(OffloadedTopic {
            ready: ready_tx,
            free: free_rx,
            worker: offload.thread(),
            shared: offload.shared.clone(),
            waits: AtomicU64::new(0),
        }))
    }

    /// [`direct`](Self::direct), or [`offloaded`](Self::offloaded) with `offload`.
    pub fn new(publisher: Publisher<M>, offload: Option<&Offload>, capacity: usize) -> Self {
        match offload {
            Some(o) => Self::offloaded(publisher, o, capacity),
            None => Self::direct(publisher),
        }
    }

    /// Publishes a copy of `message` (errors are the publisher's: counted and logged).
    pub fn send(&self, message: &M) {
        match &self.0 {
            OutletInner::Direct(p) => p.send(message.clone()),
            OutletInner::Offloaded(t) => {
                let mut slot = match t.free.try_recv() {
                    Ok(slot) => slot,
                    Err(_) => {
                        t.waits.fetch_add(1, Ordering::Relaxed);
                        loop {
                            t.worker.unpark();
                            match t.free.recv_timeout(Duration::from_millis(1)) {
                                Ok(slot) => break slot,
                                // The worker has stopped (shutdown): nothing will publish it.
                                Err(RecvTimeoutError::Timeout) if !t.shared.stop.load(Ordering::Acquire) => {}
                                Err(_) => return,
                            }
                        }
                    }
                };
                slot.refill(message);
                let _queued = t.ready.try_send(slot);
                t.worker.unpark();
            }
        }
    }

    /// Times the loop waited for a free slot (the worker was `capacity` messages behind).
    pub fn pool_waits(&self) -> u64 {
        match &self.0 {
            OutletInner::Direct(_) => 0,
            OutletInner::Offloaded(t) => t.waits.load(Ordering::Relaxed),
        }
    }
}
