//! The hardware interface across two processes over shared memory (iceoryx2): a driver
//! process publishes each tick's motor state and IMU sample, the 1 kHz chain answers with
//! the motor command, both in motor space with the conventions of params/hardware.yaml, as
//! on the `/hw/*` topics. No serialisation and no socket on the data path: a sample is
//! copied into shared memory and the other side is woken by an iceoryx2 event.
//!
//! The chain's side is a [`Hardware`] ([`ShmHardware`], `chain --hardware shm`); the
//! driver's side is [`ShmDriver`] (`fake_hw --link shm`, or a real driver). One link has one
//! driver and one chain: a second of either is refused when it opens the link.

use std::time::{Duration, Instant};

use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use l04_hardware::{Hardware, HardwareError};
use l04_msgs::builtin_interfaces::Time;
use l04_msgs::geometry_msgs::{Quaternion, Vector3};
use l04_msgs::l04_msgs::{MotorCommand, MotorState};
use l04_msgs::sensor_msgs::Imu;
use thiserror::Error;

/// Motors a sample carries at most (the L04 has 10).
pub const MAX_MOTORS: usize = 16;

/// Samples a side keeps unread: a reader that fell behind takes the newest (state) or each
/// in order (commands); older ones are dropped (safe overflow).
const BUFFER: usize = 4;

/// The link's default name (`--shm-link`): tests and parallel sims use their own.
pub const DEFAULT_LINK: &str = "l04/hw";

/// Tick k's motor state and IMU sample, as the drivers measured them.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("l04::hw::State")]
pub struct StateSample {
    pub tick: u64,
    pub stamp_sec: i32,
    pub stamp_nanosec: u32,
    pub motors: u32,
    pub position: [f64; MAX_MOTORS],
    pub velocity: [f64; MAX_MOTORS],
    pub effort: [f64; MAX_MOTORS],
    pub orientation_xyzw: [f64; 4],
    pub angular_velocity: [f64; 3],
    pub linear_acceleration: [f64; 3],
}

/// The command answering a tick: efforts, and the drivers' PD setpoints when they run one
/// (`setpoints` is 0 or `motors`).
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("l04::hw::Command")]
pub struct CommandSample {
    pub tick: u64,
    pub stamp_sec: i32,
    pub stamp_nanosec: u32,
    pub motors: u32,
    pub setpoints: u32,
    pub effort: [f64; MAX_MOTORS],
    pub position: [f64; MAX_MOTORS],
    pub kp: [f64; MAX_MOTORS],
    pub kd: [f64; MAX_MOTORS],
}

#[derive(Debug, Error)]
pub enum ShmError {
    #[error("shared-memory link `{link}`: {what}: {detail}")]
    Setup { link: String, what: &'static str, detail: String },
    #[error("{motors} motors: a shared-memory sample carries at most {MAX_MOTORS}")]
    TooManyMotors { motors: usize },
    #[error("a state's arrays differ in length (position {position}, velocity {velocity}, effort {effort})")]
    Lengths { position: usize, velocity: usize, effort: usize },
    #[error("a command's setpoints ({setpoints}) are neither empty nor one per motor ({motors})")]
    Setpoints { setpoints: usize, motors: usize },
    #[error("a malformed sample from the other side ({motors} motors, {setpoints} setpoints; at most {MAX_MOTORS})")]
    Malformed { motors: u32, setpoints: u32 },
    #[error("shared-memory {what} failed: {detail}")]
    Transfer { what: &'static str, detail: String },
}

fn checked_len(n: usize) -> Result<u32, ShmError> {
    if n > MAX_MOTORS { Err(ShmError::TooManyMotors { motors: n }) } else { Ok(n as u32) }
}

/// `into` = the first `n` values of `from`, reusing its allocation.
fn copy_into(into: &mut Vec<f64>, from: &[f64]) {
    into.clear();
    into.extend_from_slice(from);
}

fn padded(from: &[f64]) -> [f64; MAX_MOTORS] {
    let mut out = [0.0; MAX_MOTORS];
    out[..from.len()].copy_from_slice(from);
    out
}

impl StateSample {
    /// The sample of `state` and `imu` (`state`'s stamp for both).
    pub fn new(state: &MotorState, imu: &Imu) -> Result<Self, ShmError> {
        let (position, velocity, effort) = (state.position.len(), state.velocity.len(), state.effort.len());
        if position != velocity || position != effort {
            // The bridge refuses such a state; keep the lengths' mismatch visible rather than pad it.
            return Err(ShmError::Lengths { position, velocity, effort });
        }
        let motors = checked_len(position)?;
        let (o, w, a) = (&imu.orientation, &imu.angular_velocity, &imu.linear_acceleration);
        Ok(Self {
            tick: state.tick,
            stamp_sec: state.header.stamp.sec,
            stamp_nanosec: state.header.stamp.nanosec,
            motors,
            position: padded(&state.position),
            velocity: padded(&state.velocity),
            effort: padded(&state.effort),
            orientation_xyzw: [o.x, o.y, o.z, o.w],
            angular_velocity: [w.x, w.y, w.z],
            linear_acceleration: [a.x, a.y, a.z],
        })
    }

    /// Into `state` and `imu` in place (their vectors reused; `imu`'s frame and covariances kept).
    pub fn write_to(&self, state: &mut MotorState, imu: &mut Imu) -> Result<(), ShmError> {
        let n = self.motors as usize;
        if n > MAX_MOTORS {
            return Err(ShmError::Malformed { motors: self.motors, setpoints: 0 });
        }
        state.tick = self.tick;
        state.header.stamp = Time { sec: self.stamp_sec, nanosec: self.stamp_nanosec };
        copy_into(&mut state.position, &self.position[..n]);
        copy_into(&mut state.velocity, &self.velocity[..n]);
        copy_into(&mut state.effort, &self.effort[..n]);
        imu.header.stamp = state.header.stamp;
        let [x, y, z, w] = self.orientation_xyzw;
        imu.orientation = Quaternion { x, y, z, w };
        let v = |v: [f64; 3]| Vector3 { x: v[0], y: v[1], z: v[2] };
        imu.angular_velocity = v(self.angular_velocity);
        imu.linear_acceleration = v(self.linear_acceleration);
        Ok(())
    }
}

impl CommandSample {
    pub fn new(command: &MotorCommand) -> Result<Self, ShmError> {
        let motors = checked_len(command.effort.len())?;
        let setpoints = command.position.len();
        if setpoints != 0 && (setpoints != command.effort.len() || command.kp.len() != setpoints || command.kd.len() != setpoints) {
            return Err(ShmError::Setpoints { setpoints, motors: command.effort.len() });
        }
        Ok(Self {
            tick: command.tick,
            stamp_sec: command.header.stamp.sec,
            stamp_nanosec: command.header.stamp.nanosec,
            motors,
            setpoints: setpoints as u32,
            effort: padded(&command.effort),
            position: padded(&command.position),
            kp: padded(&command.kp),
            kd: padded(&command.kd),
        })
    }

    /// Into `command` in place (its vectors reused).
    pub fn write_to(&self, command: &mut MotorCommand) -> Result<(), ShmError> {
        let (n, s) = (self.motors as usize, self.setpoints as usize);
        if n > MAX_MOTORS || (s != 0 && s != n) {
            return Err(ShmError::Malformed { motors: self.motors, setpoints: self.setpoints });
        }
        command.tick = self.tick;
        command.header.stamp = Time { sec: self.stamp_sec, nanosec: self.stamp_nanosec };
        copy_into(&mut command.effort, &self.effort[..n]);
        copy_into(&mut command.position, &self.position[..s]);
        copy_into(&mut command.kp, &self.kp[..s]);
        copy_into(&mut command.kd, &self.kd[..s]);
        Ok(())
    }
}

/// One side of the link: it publishes `Out` on one service and takes `In` from the other,
/// each service with an event that wakes the reader.
struct Port<Out: std::fmt::Debug + ZeroCopySend + 'static, In: std::fmt::Debug + ZeroCopySend + Copy + 'static> {
    // Declared first: the ports go before the node that owns them.
    publisher: Publisher<ipc::Service, Out, ()>,
    notifier: Notifier<ipc::Service>,
    subscriber: Subscriber<ipc::Service, In, ()>,
    listener: Listener<ipc::Service>,
    _node: Node<ipc::Service>,
    wakeups: std::cell::Cell<Wakeups>,
}

/// How the waits of one side ended with a sample: a poll saw it, or its event woke the thread.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Wakeups {
    pub polled: u64,
    pub woken: u64,
}

impl<Out: std::fmt::Debug + ZeroCopySend + 'static, In: std::fmt::Debug + ZeroCopySend + Copy + 'static> Port<Out, In> {
    fn open(link: &str, out_name: &str, in_name: &str) -> Result<Self, ShmError> {
        let err = |what: &'static str| move |detail: String| ShmError::Setup { link: link.to_owned(), what, detail };
        // The process handles its own signals (l04_ros): iceoryx2 must not install handlers.
        // iceoryx2's defaults (its global config would look for a file and warn when none is there).
        let node = NodeBuilder::new()
            .config(&Config::default())
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| err("node")(format!("{e:?}")))?;
        // A process killed before it closed the link left its ports registered: a new
        // driver or chain could not take their place.
        let cleaned = node.try_cleanup_dead_nodes();
        if cleaned.cleanups > 0 || cleaned.failed_cleanups > 0 {
            tracing::info!(link, cleaned = cleaned.cleanups, failed = cleaned.failed_cleanups, "removed the resources of dead shared-memory peers");
        }
        let service_name =
            |name: &str| -> Result<ServiceName, ShmError> { format!("{link}/{name}").as_str().try_into().map_err(|e| err("service name")(format!("{e:?}"))) };
        let (out_name, in_name) = (service_name(out_name)?, service_name(in_name)?);
        let pubsub_out = Self::pubsub::<Out>(&node, &out_name).map_err(err("samples out"))?;
        let pubsub_in = Self::pubsub::<In>(&node, &in_name).map_err(err("samples in"))?;
        let event = |name: &ServiceName| node.service_builder(name).event().open_or_create().map_err(|e| format!("{e:?}"));
        let (event_out, event_in) = (event(&out_name).map_err(err("event out"))?, event(&in_name).map_err(err("event in"))?);
        let publisher = pubsub_out.publisher_builder().create().map_err(|e| err("publisher (is another peer on this side of the link?)")(format!("{e:?}")))?;
        let subscriber =
            pubsub_in.subscriber_builder().create().map_err(|e| err("subscriber (is another peer on this side of the link?)")(format!("{e:?}")))?;
        let notifier = event_out.notifier_builder().create().map_err(|e| err("notifier")(format!("{e:?}")))?;
        let listener = event_in.listener_builder().create().map_err(|e| err("listener")(format!("{e:?}")))?;
        Ok(Self { publisher, notifier, subscriber, listener, _node: node, wakeups: Default::default() })
    }

    /// One writer and one reader per direction; both sides open it with the same settings.
    fn pubsub<T: std::fmt::Debug + ZeroCopySend + 'static>(
        node: &Node<ipc::Service>,
        name: &ServiceName,
    ) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>, String> {
        node.service_builder(name)
            .publish_subscribe::<T>()
            .max_publishers(1)
            .max_subscribers(1)
            .history_size(0)
            .subscriber_max_buffer_size(BUFFER)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(|e| format!("{e:?}"))
    }

    fn send(&self, sample: Out) -> Result<(), ShmError> {
        let transfer = |what| move |e: String| ShmError::Transfer { what, detail: e };
        self.publisher.send_copy(sample).map_err(|e| transfer("send")(format!("{e:?}")))?;
        self.notifier.notify().map_err(|e| transfer("notify")(format!("{e:?}")))?;
        Ok(())
    }

    fn count(&self, f: impl FnOnce(&mut Wakeups)) {
        let mut w = self.wakeups.get();
        f(&mut w);
        self.wakeups.set(w);
    }

    fn try_receive(&self) -> Result<Option<In>, ShmError> {
        let sample = self.subscriber.receive().map_err(|e| ShmError::Transfer { what: "receive", detail: format!("{e:?}") })?;
        Ok(sample.map(|s| *s))
    }

    /// Until a sample is waiting or `timeout` passes: polling for the first `spin` of it, then
    /// blocked on the other side's event (a notification may be for a sample already taken:
    /// the caller receives, then waits again). Measured with a two-process ping-pong on this
    /// VM: round trip p50 27 µs sleeping on the events (57 µs under SCHED_FIFO), 7–8 µs polling.
    fn wait(&self, timeout: Duration, spin: Duration) -> Result<(), ShmError> {
        let started = Instant::now();
        let spin = spin.min(timeout);
        while started.elapsed() < spin {
            if self.subscriber.has_samples().map_err(|e| ShmError::Transfer { what: "poll", detail: format!("{e:?}") })? {
                // Its notification is spent here, so that the next wait blocks.
                let _ = self.listener.try_wait(|_| {});
                self.count(|w| w.polled += 1);
                return Ok(());
            }
            std::hint::spin_loop();
        }
        // iceoryx2 0.10's `timed_wait` overshoots a timeout under 10 ms to ~8 ms (measured on
        // this VM: 100 µs → 8–10 ms), which would miss every deadline: wait on the event's
        // socket with ppoll, exact to the µs, then collect what came without blocking.
        let rest = timeout - spin;
        let ts = libc::timespec { tv_sec: rest.as_secs() as libc::time_t, tv_nsec: rest.subsec_nanos() as libc::c_long };
        // SAFETY: the descriptor is the listener's, open while `self` lives; ppoll only reads it.
        let mut fd = libc::pollfd { fd: unsafe { self.listener.file_descriptor().native_handle() }, events: libc::POLLIN, revents: 0 };
        // SAFETY: one valid pollfd, a valid timespec, no signal mask.
        let ready = unsafe { libc::ppoll(&mut fd, 1, &ts, std::ptr::null()) };
        if ready < 0 {
            let e = std::io::Error::last_os_error();
            // A signal (a stop request) ended the wait early: the caller's loop sees it.
            return if e.kind() == std::io::ErrorKind::Interrupted { Ok(()) } else { Err(ShmError::Transfer { what: "wait", detail: e.to_string() }) };
        }
        if ready > 0 {
            match self.listener.try_wait(|_| {}) {
                Ok(_) | Err(ListenerWaitError::InterruptSignal) => {}
                Err(e) => return Err(ShmError::Transfer { what: "wait", detail: format!("{e:?}") }),
            }
            // Not a notification left over from a sample a poll already took.
            if self.subscriber.has_samples().unwrap_or(false) {
                self.count(|w| w.woken += 1);
            }
        }
        Ok(())
    }
}

const STATE: &str = "state";
const COMMAND: &str = "command";

/// The chain's side: the hardware behind a shared-memory link.
pub struct ShmHardware {
    port: Port<CommandSample, StateSample>,
    read_wait: Duration,
    spin: Duration,
    /// When the last state came, and the interval before it: the next is expected one
    /// interval on (1 ms in real time; in lockstep as soon as the driver has stepped).
    last_arrival: Option<Instant>,
    interval: Option<Duration>,
    /// States read past because a newer one was there (the chain fell behind).
    pub skipped_states: u64,
}

impl ShmHardware {
    /// `read_wait`: how long a read waits for a tick before it returns
    /// [`HardwareError::NoTick`] (the loop runs its watchdogs and reads again). `spin`: how
    /// long before the next state is due the read polls for it instead of sleeping on the
    /// driver's event (and as long after; 0: always sleep).
    pub fn open(link: &str, read_wait: Duration, spin: Duration) -> Result<Self, ShmError> {
        Ok(Self { port: Port::open(link, COMMAND, STATE)?, read_wait, spin, last_arrival: None, interval: None, skipped_states: 0 })
    }

    /// How this side's waits for a state ended.
    pub fn wakeups(&self) -> Wakeups {
        self.port.wakeups.get()
    }

    fn arrived(&mut self) {
        let now = Instant::now();
        self.interval = self.last_arrival.map(|t| now - t);
        self.last_arrival = Some(now);
    }

    /// The next wait: sleep on the event until `spin` before the next state is due (its
    /// notification wakes the read sooner), poll from there to `spin` after it, sleep after.
    fn next_wait(&self, now: Instant, left: Duration) -> (Duration, Duration) {
        let (Some(last), Some(interval)) = (self.last_arrival, self.interval) else { return (left, Duration::ZERO) };
        let due = last + interval;
        let spin_from = due.checked_sub(self.spin).unwrap_or(due);
        let spin_to = due + self.spin;
        if now < spin_from {
            ((spin_from - now).min(left), Duration::ZERO)
        } else if now < spin_to {
            let spin = (spin_to - now).min(left);
            (spin, spin)
        } else {
            (left, Duration::ZERO)
        }
    }
}

fn failed(e: ShmError) -> HardwareError {
    HardwareError::Failed(Box::new(e))
}

impl Hardware for ShmHardware {
    fn read(&mut self, state: &mut MotorState, imu: &mut Imu) -> Result<(), HardwareError> {
        let deadline = Instant::now() + self.read_wait;
        loop {
            let mut newest = None;
            while let Some(sample) = self.port.try_receive().map_err(failed)? {
                self.skipped_states += u64::from(newest.is_some());
                newest = Some(sample);
            }
            if let Some(sample) = newest {
                self.arrived();
                return sample.write_to(state, imu).map_err(failed);
            }
            let now = Instant::now();
            let left = deadline.saturating_duration_since(now);
            if left.is_zero() {
                return Err(HardwareError::NoTick { waited: self.read_wait });
            }
            let (wait, spin) = self.next_wait(now, left);
            self.port.wait(wait, spin).map_err(failed)?;
        }
    }

    fn write(&mut self, command: &MotorCommand) -> Result<(), HardwareError> {
        let sample = CommandSample::new(command)
            .map_err(|_| HardwareError::Refused { tick: command.tick, reason: "more motors than the link carries, or mismatched setpoints" })?;
        self.port.send(sample).map_err(failed)
    }
}

/// The driver's side: publishes each tick's state, takes the chain's commands.
pub struct ShmDriver {
    port: Port<StateSample, CommandSample>,
}

impl ShmDriver {
    pub fn open(link: &str) -> Result<Self, ShmError> {
        Ok(Self { port: Port::open(link, STATE, COMMAND)? })
    }

    /// How this side's waits for a command ended.
    pub fn wakeups(&self) -> Wakeups {
        self.port.wakeups.get()
    }

    /// Tick k's state and IMU sample to the chain, which wakes.
    pub fn send_state(&self, state: &MotorState, imu: &Imu) -> Result<(), ShmError> {
        self.port.send(StateSample::new(state, imu)?)
    }

    /// The next command the chain sent, into `command` in place; false if none is waiting.
    pub fn try_take_command(&self, command: &mut MotorCommand) -> Result<bool, ShmError> {
        match self.port.try_receive()? {
            Some(sample) => sample.write_to(command).map(|()| true),
            None => Ok(false),
        }
    }

    /// Until a command is waiting or `timeout` passes, polling for the first `spin` of it (a
    /// driver that just sent the state expects the command within tens of µs).
    pub fn wait(&self, timeout: Duration, spin: Duration) -> Result<(), ShmError> {
        self.port.wait(timeout, spin)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(n: usize) -> MotorState {
        MotorState {
            tick: 7,
            position: (0..n).map(|i| i as f64).collect(),
            velocity: (0..n).map(|i| -(i as f64)).collect(),
            effort: vec![0.5; n],
            ..MotorState::default()
        }
    }

    #[test]
    fn a_state_goes_through_a_sample_unchanged() {
        let mut imu = Imu { orientation: Quaternion { x: 0.1, y: 0.2, z: 0.3, w: 0.9 }, ..Imu::default() };
        imu.angular_velocity.z = 1.5;
        let sample = StateSample::new(&state(10), &imu).unwrap();
        let (mut back, mut imu_back) = (MotorState::default(), Imu::default());
        sample.write_to(&mut back, &mut imu_back).unwrap();
        assert_eq!(back, state(10));
        assert_eq!(imu_back.orientation, imu.orientation);
        assert_eq!(imu_back.angular_velocity.z, 1.5);
    }

    #[test]
    fn too_many_motors_or_mismatched_setpoints_are_refused() {
        assert!(matches!(StateSample::new(&state(MAX_MOTORS + 1), &Imu::default()), Err(ShmError::TooManyMotors { .. })));
        let ragged = MotorState { effort: vec![0.0; 9], ..state(10) };
        assert!(matches!(StateSample::new(&ragged, &Imu::default()), Err(ShmError::Lengths { position: 10, velocity: 10, effort: 9 })));
        let command = MotorCommand { effort: vec![0.0; 10], position: vec![0.0; 10], kp: vec![1.0; 9], kd: vec![0.0; 10], ..MotorCommand::default() };
        assert!(matches!(CommandSample::new(&command), Err(ShmError::Setpoints { .. })));
        let mut sample = CommandSample::new(&MotorCommand { effort: vec![1.0; 10], ..MotorCommand::default() }).unwrap();
        sample.motors = 99;
        assert!(matches!(sample.write_to(&mut MotorCommand::default()), Err(ShmError::Malformed { .. })));
    }

    #[test]
    fn a_command_keeps_its_setpoints_or_their_absence() {
        let with = MotorCommand { tick: 3, effort: vec![1.0; 10], position: vec![0.2; 10], kp: vec![30.0; 10], kd: vec![0.5; 10], ..MotorCommand::default() };
        let without = MotorCommand { tick: 4, effort: vec![-1.0; 10], ..MotorCommand::default() };
        for command in [with, without] {
            let mut back = MotorCommand::default();
            CommandSample::new(&command).unwrap().write_to(&mut back).unwrap();
            assert_eq!(back, command);
        }
    }

    #[test]
    fn the_read_sleeps_until_shortly_before_the_next_state_then_polls() {
        let link = format!("l04_test_wait/{}", std::process::id());
        let mut hw = ShmHardware::open(&link, Duration::from_millis(5), Duration::from_micros(50)).unwrap();
        let t0 = Instant::now();
        let left = Duration::from_millis(5);
        // No rhythm yet: sleep on the event.
        assert_eq!(hw.next_wait(t0, left), (left, Duration::ZERO));
        hw.last_arrival = Some(t0);
        hw.interval = Some(Duration::from_millis(1));
        let us = Duration::from_micros;
        assert_eq!(hw.next_wait(t0 + us(100), left), (us(850), Duration::ZERO));
        assert_eq!(hw.next_wait(t0 + us(980), left), (us(70), us(70)));
        assert_eq!(hw.next_wait(t0 + us(1100), left), (left, Duration::ZERO));
        // Never past the read's own deadline.
        assert_eq!(hw.next_wait(t0 + us(100), us(10)), (us(10), Duration::ZERO));
    }

    /// Both sides in one process (two iceoryx2 nodes): a state reaches the chain's side, a
    /// command the driver's; a second driver on the link is refused; a chain that fell
    /// behind reads the newest state.
    #[test]
    fn state_and_command_cross_the_link() {
        let link = format!("l04_test/{}", std::process::id());
        let driver = ShmDriver::open(&link).unwrap();
        let mut chain = ShmHardware::open(&link, Duration::from_millis(20), Duration::from_micros(50)).unwrap();
        assert!(ShmDriver::open(&link).is_err(), "one driver per link");
        let (mut got, mut imu) = (MotorState::default(), Imu::default());
        assert!(matches!(chain.read(&mut got, &mut imu), Err(HardwareError::NoTick { .. })));
        for tick in [7, 8] {
            driver.send_state(&MotorState { tick, ..state(10) }, &Imu::default()).unwrap();
        }
        chain.read(&mut got, &mut imu).unwrap();
        assert_eq!((got.tick, chain.skipped_states), (8, 1));
        chain.write(&MotorCommand { tick: 8, effort: vec![2.0; 10], ..MotorCommand::default() }).unwrap();
        let mut command = MotorCommand::default();
        driver.wait(Duration::from_millis(100), Duration::from_micros(100)).unwrap();
        assert!(driver.try_take_command(&mut command).unwrap());
        assert_eq!((command.tick, command.effort.len()), (8, 10));
        assert!(!driver.try_take_command(&mut command).unwrap());
    }
}
