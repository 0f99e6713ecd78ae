//! Offscreen frames of the simulated robot (feature `render`): MuJoCo's own renderer on a
//! headless EGL context (Mesa's llvmpipe when there is no GPU), a camera that follows the base.

use std::io::BufWriter;
use std::path::Path;

use mujoco_rs::prelude::MjvCamera;
use mujoco_rs::renderer::{MjRenderer, RendererError};
use thiserror::Error;

use crate::L04Sim;

#[derive(Debug, Error)]
pub enum RenderError {
    #[error("no offscreen OpenGL context: {0} (headless rendering needs EGL with Mesa: apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri)")]
    Context(String),
    #[error("rendering a frame: {0}")]
    Frame(String),
    #[error("{path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("{path}: encoding PNG: {message}")]
    Png { path: String, message: String },
    #[error("frame size {width}x{height} refused: both must be 16..=4096")]
    Size { width: usize, height: usize },
}

/// Where the camera looks from, relative to the base it follows.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraView {
    pub distance_m: f64,
    /// Around the vertical, from the world x axis (MuJoCo's convention, degrees).
    pub azimuth_deg: f64,
    /// Negative looks down (degrees).
    pub elevation_deg: f64,
}

impl Default for CameraView {
    /// Three-quarter view from the front left, slightly above: both legs and the torso visible.
    fn default() -> Self {
        Self { distance_m: 2.6, azimuth_deg: 135.0, elevation_deg: -15.0 }
    }
}

/// An 8-bit RGB image, rows top to bottom.
#[derive(Clone, Debug, PartialEq)]
pub struct RgbImage {
    pub width: usize,
    pub height: usize,
    pub pixels: Vec<u8>,
}

impl RgbImage {
    pub fn pixel(&self, x: usize, y: usize) -> [u8; 3] {
        let i = 3 * (y * self.width + x);
        [self.pixels[i], self.pixels[i + 1], self.pixels[i + 2]]
    }

    /// Mean absolute difference per channel (0–255): how much two frames of one size differ.
    pub fn mean_abs_diff(&self, other: &RgbImage) -> f64 {
        assert_eq!((self.width, self.height), (other.width, other.height), "frames of different sizes");
        let sum: u64 = self.pixels.iter().zip(&other.pixels).map(|(a, b)| u64::from(a.abs_diff(*b))).sum();
        sum as f64 / self.pixels.len().max(1) as f64
    }

    /// Averages `factor`×`factor` blocks (a contact sheet's thumbnails).
    pub fn downscaled(&self, factor: usize) -> RgbImage {
        let factor = factor.max(1);
        let (width, height) = (self.width / factor, self.height / factor);
        let mut pixels = Vec::with_capacity(3 * width * height);
        for y in 0..height {
            for x in 0..width {
                let mut sum = [0u32; 3];
                for dy in 0..factor {
                    for dx in 0..factor {
                        let p = self.pixel(x * factor + dx, y * factor + dy);
                        sum.iter_mut().zip(p).for_each(|(s, v)| *s += u32::from(v));
                    }
                }
                let n = (factor * factor) as u32;
                pixels.extend(sum.map(|s| ((s + n / 2) / n) as u8));
            }
        }
        RgbImage { width, height, pixels }
    }

    /// The images side by side, in order, on one row (all must share a height).
    pub fn strip(images: &[RgbImage]) -> RgbImage {
        let height = images.first().map_or(0, |i| i.height);
        assert!(images.iter().all(|i| i.height == height), "strip of images of different heights");
        let width = images.iter().map(|i| i.width).sum();
        let mut pixels = Vec::with_capacity(3 * width * height);
        for y in 0..height {
            for image in images {
                pixels.extend_from_slice(&image.pixels[3 * y * image.width..3 * (y + 1) * image.width]);
            }
        }
        RgbImage { width, height, pixels }
    }

    pub fn write_png(&self, path: &Path) -> Result<(), RenderError> {
        let io = |source| RenderError::Io { path: path.display().to_string(), source };
        let png = |e: png::EncodingError| RenderError::Png { path: path.display().to_string(), message: e.to_string() };
        let file = std::fs::File::create(path).map_err(io)?;
        let mut encoder = png::Encoder::new(BufWriter::new(file), self.width as u32, self.height as u32);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        encoder.set_compression(png::Compression::Fast);
        let mut writer = encoder.write_header().map_err(png)?;
        writer.write_image_data(&self.pixels).map_err(png)?;
        writer.finish().map_err(png)
    }
}

/// MuJoCo's offscreen renderer for one [`L04Sim`], its camera following the base.
pub struct SimRenderer {
    renderer: MjRenderer,
    view: CameraView,
    size: (usize, usize),
    /// Whether a scene was drawn: a renderer's first scene update draws a few pixels a few
    /// levels off every later one (measured: mean 0.016 of 255), so the first frame is drawn
    /// twice and every frame is the same function of the state.
    warm: bool,
}

impl SimRenderer {
    pub fn new(sim: &L04Sim, width: usize, height: usize, view: CameraView) -> Result<Self, RenderError> {
        if !(16..=4096).contains(&width) || !(16..=4096).contains(&height) {
            return Err(RenderError::Size { width, height });
        }
        let renderer = MjRenderer::builder().width(width as u32).height(height as u32).build(sim.model()).map_err(|e| RenderError::Context(e.to_string()))?;
        Ok(Self { renderer, view, size: (width, height), warm: false })
    }

    /// The scene as the sim's state is now (run [`L04Sim::kinematics`] after setting a pose):
    /// one state, one picture, whichever frame of the renderer it is.
    pub fn frame(&mut self, sim: &mut L04Sim) -> Result<RgbImage, RenderError> {
        let frame = |e: RendererError| RenderError::Frame(e.to_string());
        let [x, y, _] = sim.base_position();
        // Follow the base over the floor at a fixed height: a bobbing camera hides the bob.
        let mut camera = MjvCamera::new_free(sim.model());
        camera.lookat = [x, y, 0.55];
        camera.distance = self.view.distance_m;
        camera.azimuth = self.view.azimuth_deg;
        camera.elevation = self.view.elevation_deg;
        self.renderer.set_camera(camera);
        if !self.warm {
            self.renderer.sync_data(&mut sim.data).map_err(frame)?;
            self.renderer.render().map_err(frame)?;
            self.warm = true;
        }
        self.renderer.sync_data(&mut sim.data).map_err(frame)?;
        self.renderer.render().map_err(frame)?;
        let pixels = self.renderer.rgb_flat().ok_or_else(|| RenderError::Frame("RGB rendering is off".into()))?.to_vec();
        let (width, height) = self.size;
        Ok(RgbImage { width, height, pixels })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(width: usize, height: usize, f: impl Fn(usize, usize) -> [u8; 3]) -> RgbImage {
        let pixels = (0..height).flat_map(|y| (0..width).map(move |x| (x, y))).flat_map(|(x, y)| f(x, y)).collect();
        RgbImage { width, height, pixels }
    }

    #[test]
    fn downscaling_averages_blocks_and_a_strip_keeps_each_image_in_order() {
        let checker = image(4, 2, |x, _| if x % 2 == 0 { [0, 100, 200] } else { [10, 110, 210] });
        let small = checker.downscaled(2);
        assert_eq!((small.width, small.height), (2, 1));
        assert_eq!(small.pixel(0, 0), [5, 105, 205]);
        let red = image(2, 1, |_, _| [255, 0, 0]);
        let strip = RgbImage::strip(&[small.clone(), red.clone()]);
        assert_eq!((strip.width, strip.height), (4, 1));
        assert_eq!([strip.pixel(1, 0), strip.pixel(2, 0)], [[5, 105, 205], [255, 0, 0]]);
        assert_eq!(red.mean_abs_diff(&red), 0.0);
        assert!((red.mean_abs_diff(&image(2, 1, |_, _| [0, 0, 0])) - 85.0).abs() < 1e-9);
    }
}
