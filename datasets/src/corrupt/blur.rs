//! The blur kinds with ImageNet-C's parameters: Gaussian (scikit-image's `gaussian`), defocus
//! (a disk) and motion (ImageMagick's `-motion-blur`), on HWC-interleaved f32 images.

use super::filter::{
    convolve, disk, fixed_gaussian_kernel, gaussian_kernel, motion_taps, separable,
};
use super::FloatImage;
use rayon::prelude::*;
use tensor::dropout::SplitMix64;

/// Gaussian sigma per severity.
const SIGMA: [f64; 5] = [1.0, 2.0, 3.0, 4.0, 6.0];

/// Defocus disk radius and anti-aliasing sigma per severity.
const DEFOCUS: [(usize, f64); 5] = [(3, 0.1), (4, 0.5), (6, 0.5), (8, 0.5), (10, 0.5)];

/// Motion-blur ImageMagick radius and sigma per severity.
const MOTION: [(f32, f32); 5] = [
    (10.0, 3.0),
    (15.0, 5.0),
    (15.0, 8.0),
    (15.0, 12.0),
    (20.0, 15.0),
];

/// ImageNet-C `gaussian_blur`: `skimage.filters.gaussian(x, sigma, channel_axis=-1)`, i.e.
/// scipy's separable kernel truncated at 4 sigma, borders `'nearest'`.
pub(crate) fn gaussian(img: &mut FloatImage, severity: usize) {
    let k = gaussian_kernel(SIGMA[severity - 1], 4.0);
    separable(&mut img.data, img.width, img.height, img.channels, &k);
    clip(&mut img.data);
}

/// ImageNet-C `defocus_blur`: a flat disk, anti-aliased by a 3-tap (5-tap beyond radius 8)
/// Gaussian. ImageNet-C blurs the disk inside a fixed kernel array and filters with reflected
/// borders; here the two filters run in turn with replicated borders, which differs only
/// where the disk reaches the array's edge and at the image border.
pub(crate) fn defocus(img: &mut FloatImage, severity: usize) {
    let (r, alias) = DEFOCUS[severity - 1];
    let k = fixed_gaussian_kernel(if r <= 8 { 3 } else { 5 }, alias);
    let (w, h, ch) = (img.width, img.height, img.channels);
    disk(&mut img.data, w, h, ch, r);
    separable(&mut img.data, w, h, ch, &k);
    clip(&mut img.data);
}

/// ImageNet-C `motion_blur`: ImageMagick's motion blur at an angle uniform in [-45, 45]
/// degrees.
pub(crate) fn motion(img: &mut FloatImage, severity: usize, rng: &mut SplitMix64) {
    let (r, sigma) = MOTION[severity - 1];
    let angle = -45.0 + 90.0 * rng.uniform();
    let taps = motion_taps(r, sigma, angle);
    convolve(&mut img.data, img.width, img.height, img.channels, &taps);
    clip(&mut img.data);
}

/// Clips to [0, 1] as ImageNet-C does (a normalised kernel only overshoots by rounding).
fn clip(v: &mut [f32]) {
    v.par_chunks_mut(super::PAR_CHUNK)
        .for_each(|c| c.iter_mut().for_each(|x| *x = x.clamp(0.0, 1.0)));
}
