//! MuJoCo's interactive viewer on a desktop (feature `viewer`): a window showing the sim as it
//! runs, redrawn every 1/[`SimViewer::REFRESH_HZ`] s of *sim* time. Rendering runs on the
//! caller's thread, so a redraw takes time from the sim loop: ~115 ms at 1280×800 on Mesa's
//! llvmpipe (measured under Xvfb), where the sim then runs slower than real time; a GPU's
//! redraw is far cheaper (not measured here).

use mujoco_rs::viewer::MjViewer;
use thiserror::Error;

use crate::L04Sim;

#[derive(Debug, Error)]
pub enum ViewerError {
    #[error("no desktop to open the viewer on: neither DISPLAY nor WAYLAND_DISPLAY is set (use `l04 render BAG` on a headless machine)")]
    NoDisplay,
    #[error("opening the MuJoCo viewer: {0}")]
    Open(String),
    #[error("the MuJoCo viewer failed: {0}")]
    Render(String),
}

pub struct SimViewer {
    viewer: MjViewer,
    /// Sim time of the last redraw.
    last_s: Option<f64>,
}

impl SimViewer {
    pub const REFRESH_HZ: f64 = 30.0;

    pub fn open(sim: &L04Sim) -> Result<Self, ViewerError> {
        if std::env::var_os("DISPLAY").is_none() && std::env::var_os("WAYLAND_DISPLAY").is_none() {
            return Err(ViewerError::NoDisplay);
        }
        // mujoco-rs panics when the display offers no usable GL configuration: an error here.
        let opened = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| MjViewer::builder().window_name("L04 fake_hw").build_passive(sim.model())));
        match opened {
            Ok(Ok(viewer)) => Ok(Self { viewer, last_s: None }),
            Ok(Err(e)) => Err(ViewerError::Open(e.to_string())),
            Err(_) => Err(ViewerError::Open("the display offers no usable OpenGL configuration".into())),
        }
    }

    /// False once the user closed the window.
    pub fn running(&self) -> bool {
        self.viewer.running()
    }

    /// Redraws from the sim's state if a refresh is due (cheap otherwise).
    pub fn show(&mut self, sim: &mut L04Sim) -> Result<(), ViewerError> {
        let now_s = sim.time_s();
        // A reset sim (time back to 0) redraws at once.
        let due = self.last_s.is_none_or(|t| now_s < t || now_s - t >= 1.0 / Self::REFRESH_HZ);
        if !due || !self.viewer.running() {
            return Ok(());
        }
        self.last_s = Some(now_s);
        self.viewer.sync_data(&mut sim.data);
        self.viewer.render().map_err(|e| ViewerError::Render(e.to_string()))
    }
}
