//! B-mode image of the probe's imaging plane (a ray-based convolution model
//! in the spirit of Bürger et al. 2013 and Salehi et al. 2015).
//!
//! Per scan line, marching along depth through the phantom: coupling at the
//! face, two-way attenuation `10^(-alpha f d / 10)` summed over the tissues
//! crossed, specular echoes `R = ((Z2 - Z1) / (Z2 + Z1))^2` at interfaces
//! (fading with incidence angle) with `1 - R` transmitted each way (which is
//! what shadows ribs and blocks air), and diffuse scattering from a complex
//! Gaussian scatterer field fixed in phantom coordinates, weighted by the
//! tissue's scatter amplitude. The lines are then convolved with a separable
//! point-spread function (axial, and lateral growing with depth; elevation by
//! integrating the field over the slice thickness), envelope-detected,
//! time-gain compensated, log compressed to the dynamic range, and
//! scan-converted through a precomputed lookup table into the
//! `IMAGE_SIZE` x `IMAGE_SIZE` image (pixels outside the fan are 0).
//! See [`FanGeometry`] for the image's metric scale.

mod geometry;
mod renderer;
pub mod speckle;

pub use geometry::{FanGeometry, N_LINES, N_SAMPLES};
pub use renderer::{RenderError, RenderJob, Renderer, IMAGE_PIXELS, TGC_DB_PER_CM_MHZ};
