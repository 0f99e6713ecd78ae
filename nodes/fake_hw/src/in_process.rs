//! [`SimHardware`]: the fake robot behind the in-process [`Hardware`] interface, for a loop
//! that runs the simulator in its own thread (`fake_hw --chain`): no DDS between the
//! drivers and the chain, the same drivers' model and pacing as behind the topics.

use std::time::Duration;

use l04_hardware::{Hardware, HardwareError};
use l04_msgs::l04_msgs::{MotorCommand, MotorState};
use l04_msgs::sensor_msgs::Imu;
use l04_ros::Ticker;

use crate::{CommandVerdict, FakeHardware, Pacing, Unanswered};

/// A tick the chain has not answered before any command: held (the robot is not driven
/// yet) and read again after this long, as fake_hw re-offers it on the topics.
const HOLD: Duration = Duration::from_millis(1);

pub struct SimHardware {
    hw: FakeHardware,
    pacing: Pacing,
    ticker: Ticker,
    /// A tick was read and is not yet stepped.
    read_pending: bool,
    /// The last read tick got its command.
    answered: bool,
}

impl SimHardware {
    pub fn new(hw: FakeHardware, pacing: Pacing) -> Self {
        let ticker = Ticker::new(Duration::from_secs_f64(hw.sim().timestep_s()));
        Self { hw, pacing, ticker, read_pending: false, answered: false }
    }

    pub fn fake(&self) -> &FakeHardware {
        &self.hw
    }

    pub fn fake_mut(&mut self) -> &mut FakeHardware {
        &mut self.hw
    }

    /// Real-time ticks whose deadline had passed when they were due.
    pub fn missed_ticks(&self) -> u64 {
        self.ticker.missed
    }

    /// Ends the last read tick: lockstep steps once it is answered (a tick left unanswered
    /// after the first command is a missed deadline, as behind the topics), real time at
    /// the tick's wall-clock deadline whatever came.
    fn finish_tick(&mut self) -> Result<(), HardwareError> {
        match self.pacing {
            Pacing::Lockstep if !self.answered => match self.hw.unanswered() {
                Unanswered::Hold => {
                    std::thread::sleep(HOLD);
                    return Ok(());
                }
                Unanswered::Step => {
                    // Nothing paces an in-process loop that stopped answering: one line per doubling.
                    let missed = self.hw.counters.missed_deadlines;
                    if missed.is_power_of_two() {
                        tracing::warn!(tick = self.hw.tick(), missed, "no motor command for the tick: stepping anyway (a missed deadline)");
                    }
                }
            },
            Pacing::Lockstep => {}
            Pacing::Realtime => self.ticker.wait(),
        }
        self.hw.step().map_err(|e| HardwareError::Failed(Box::new(e)))
    }
}

impl Hardware for SimHardware {
    fn read(&mut self, state: &mut MotorState, imu: &mut Imu) -> Result<(), HardwareError> {
        if self.read_pending {
            self.finish_tick()?;
        } else {
            // Real time starts at the first read, not when the simulator was loaded.
            self.ticker = Ticker::new(Duration::from_secs_f64(self.hw.sim().timestep_s()));
        }
        self.hw.motor_state(state);
        let sample = self.hw.imu();
        imu.header.stamp = state.header.stamp;
        l04_ros::convert::fill_imu(imu, &sample);
        self.read_pending = true;
        self.answered = false;
        Ok(())
    }

    fn write(&mut self, command: &MotorCommand) -> Result<(), HardwareError> {
        let reason = match self.hw.offer(command, self.pacing) {
            CommandVerdict::Accepted => {
                self.answered |= command.tick == self.hw.tick();
                return Ok(());
            }
            CommandVerdict::Malformed => "malformed (lengths or values)",
            CommandVerdict::Late => "late: it answers an earlier tick",
            CommandVerdict::Future => "it answers a tick not yet read",
        };
        Err(HardwareError::Refused { tick: command.tick, reason })
    }
}
