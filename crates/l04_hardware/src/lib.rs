//! The robot's hardware as the 1 kHz loop calls it, in the loop's own thread: read tick k's
//! motor state and IMU sample, compute, write the command answering tick k (ros2_control's
//! read → update → write, no IPC on the way). The values are in motor space with the
//! conventions of params/hardware.yaml, exactly as on the `/hw/*` topics, so a driver that
//! speaks the topics and one linked into the loop are interchangeable (docs/hardware.md).
//!
//! Implementations: the MuJoCo fake robot (`l04_fake_hw::SimHardware`, `fake_hw --chain`);
//! a driver in another process over shared memory (`l04_hw_shm::ShmHardware`, `chain
//! --hardware shm`); a real L04 driver crate implements the same trait.

use l04_msgs::l04_msgs::{MotorCommand, MotorState};
use l04_msgs::sensor_msgs::Imu;
use thiserror::Error;

/// What the 1 kHz loop needs of the hardware.
pub trait Hardware {
    /// Waits for the next tick and fills its motor state and IMU sample in place (reusing
    /// their vectors): `state.tick` numbers it, both carry its stamp. The first call returns
    /// tick 0 at once. A hardware that holds an unanswered tick (a simulator in lockstep
    /// before its first command) returns the same tick again.
    fn read(&mut self, state: &mut MotorState, imu: &mut Imu) -> Result<(), HardwareError>;

    /// The command answering the last read (`command.tick`). A tick left without one is
    /// the drivers' business, as on the topics: they hold the last setpoint, then damp after
    /// their watchdog time.
    fn write(&mut self, command: &MotorCommand) -> Result<(), HardwareError>;
}

#[derive(Debug, Error)]
pub enum HardwareError {
    /// The drivers did not take the command (the loop goes on; the drivers hold or damp).
    #[error("command for tick {tick} refused: {reason}")]
    Refused { tick: u64, reason: &'static str },
    /// No tick came within the read's wait (a driver process that went silent): the loop
    /// runs its watchdogs and reads again.
    #[error("no tick from the hardware within {waited:?}")]
    NoTick { waited: std::time::Duration },
    /// The hardware cannot go on (a simulator error, a bus that went away).
    #[error("hardware failed: {0}")]
    Failed(Box<dyn std::error::Error + Send + Sync>),
}
