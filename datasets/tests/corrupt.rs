//! The corruptions against independent answers: ImageNet-C's formulas run on numpy 2.4.6 /
//! scikit-image 0.26.0 (literals below), hand-worked point spreads, and physical invariants.

use datasets::corrupt::{corrupt_png, Corruption, FloatImage, Kind};
use datasets::image::{read_png, write_png, Image};

// Reference outputs for `reference_image()` (9 wide, 7 high, RGB), made in a throwaway venv
// with numpy 2.4.6 and scikit-image 0.26.0 by ImageNet-C's own code (Hendrycks' imagenet_c
// corruptions.py; `gaussian(x / 255, sigma, channel_axis=-1)` is its
// `gaussian(..., multichannel=True)` with the defaults truncate=4, mode='nearest'):
//   u8 arrays:  np.uint8(corruption(img, severity)), as make_imagenet_c.py saves them
//               (truncating, so ours, which round, may be 1 above);
//   *_X255:     the float result (clip(...) * 255) before that conversion, to 3 decimals.
// HWC order, value (y, x, c) at (y * 9 + x) * 3 + c.
const BLUR_S1: [u8; 189] = [
    49, 110, 164, 72, 138, 170, 99, 159, 161, 130, 153, 127, 139, 120, 115, 111, 107, 136, 99, 135,
    132, 127, 169, 89, 161, 184, 71, 92, 120, 158, 94, 145, 149, 95, 153, 143, 112, 148, 126, 140,
    134, 113, 142, 121, 135, 131, 132, 144, 143, 144, 115, 161, 141, 105, 114, 112, 138, 108, 141,
    131, 101, 143, 125, 105, 129, 112, 131, 125, 106, 155, 127, 138, 151, 129, 156, 150, 122, 134,
    145, 122, 120, 111, 125, 118, 114, 141, 123, 116, 129, 120, 113, 107, 104, 126, 106, 105, 152,
    125, 135, 152, 132, 150, 146, 118, 131, 139, 117, 107, 125, 138, 106, 122, 141, 123, 125, 126,
    129, 125, 107, 117, 136, 98, 113, 153, 114, 114, 141, 135, 117, 124, 123, 124, 124, 103, 117,
    133, 128, 127, 117, 137, 139, 117, 125, 148, 138, 104, 137, 163, 95, 116, 167, 120, 91, 139,
    152, 87, 108, 145, 118, 95, 118, 148, 99, 125, 171, 85, 123, 164, 100, 105, 156, 152, 85, 136,
    185, 97, 107, 177, 149, 76, 146, 184, 66, 114, 175, 103, 92, 153, 165,
];
const BLUR_S3: [u8; 189] = [
    78, 112, 144, 87, 118, 141, 97, 123, 137, 106, 128, 132, 114, 133, 126, 122, 139, 119, 128,
    145, 113, 134, 153, 106, 139, 160, 100, 87, 114, 142, 95, 119, 139, 103, 124, 135, 111, 128,
    131, 119, 131, 126, 125, 136, 121, 130, 141, 115, 134, 146, 111, 138, 152, 107, 96, 116, 140,
    103, 120, 137, 110, 123, 134, 116, 126, 129, 123, 130, 125, 127, 133, 121, 131, 137, 118, 134,
    141, 116, 136, 144, 114, 103, 118, 140, 109, 120, 136, 115, 123, 133, 121, 125, 128, 126, 128,
    125, 130, 131, 122, 132, 134, 120, 132, 137, 120, 132, 139, 121, 107, 119, 142, 112, 121, 138,
    118, 122, 133, 124, 125, 128, 128, 128, 124, 131, 131, 122, 132, 134, 122, 131, 137, 124, 128,
    138, 128, 108, 120, 146, 113, 121, 141, 119, 122, 135, 125, 124, 129, 130, 128, 124, 132, 132,
    123, 132, 136, 124, 129, 139, 128, 125, 140, 135, 106, 121, 152, 112, 121, 145, 119, 122, 138,
    126, 124, 130, 131, 129, 125, 133, 134, 123, 131, 139, 125, 127, 143, 132, 122, 145, 141,
];
const BLUR_S5: [u8; 189] = [
    84, 118, 139, 90, 122, 136, 95, 127, 133, 101, 132, 130, 107, 137, 127, 112, 142, 123, 117,
    148, 120, 121, 153, 117, 126, 158, 115, 87, 119, 141, 93, 123, 138, 98, 127, 135, 103, 132,
    132, 108, 136, 129, 113, 141, 126, 117, 146, 124, 121, 151, 122, 125, 155, 120, 91, 120, 143,
    95, 124, 140, 100, 128, 137, 105, 132, 135, 109, 136, 132, 113, 140, 130, 117, 144, 128, 121,
    148, 126, 124, 152, 125, 93, 122, 145, 98, 125, 142, 102, 128, 140, 106, 132, 137, 110, 135,
    135, 114, 139, 133, 117, 143, 132, 120, 147, 131, 123, 150, 130, 96, 123, 147, 100, 126, 145,
    104, 129, 142, 107, 132, 140, 111, 135, 138, 114, 139, 137, 117, 142, 136, 119, 146, 135, 121,
    149, 135, 97, 124, 150, 101, 127, 147, 105, 130, 145, 108, 132, 143, 111, 136, 141, 114, 139,
    140, 117, 142, 140, 118, 145, 140, 120, 148, 141, 99, 126, 153, 102, 128, 150, 106, 130, 148,
    109, 133, 146, 112, 136, 145, 114, 139, 144, 116, 142, 144, 118, 145, 145, 119, 147, 146,
];
const BLUR_GREY_S2: [u8; 63] = [
    69, 83, 98, 111, 119, 122, 127, 135, 144, 85, 94, 105, 115, 123, 129, 133, 138, 144, 100, 105,
    112, 120, 128, 134, 137, 139, 141, 110, 113, 118, 125, 132, 137, 138, 137, 134, 114, 116, 122,
    130, 137, 141, 138, 132, 126, 112, 115, 123, 133, 142, 144, 138, 129, 119, 103, 108, 120, 135,
    146, 148, 140, 127, 114,
];
const BLUR_S2_X255: [f32; 189] = [
    69.536, 113.501, 152.628, 83.626, 125.037, 149.685, 98.880, 132.152, 143.360, 111.473, 133.283,
    135.576, 119.026, 131.855, 128.800, 122.944, 133.641, 122.760, 127.356, 141.642, 114.957,
    135.051, 153.924, 104.736, 144.990, 166.116, 94.796, 85.653, 116.854, 146.027, 94.606, 126.287,
    142.833, 105.313, 131.600, 137.415, 115.688, 132.013, 131.563, 123.702, 130.512, 127.321,
    129.075, 131.260, 124.252, 133.537, 136.001, 119.813, 138.854, 143.182, 112.916, 144.919,
    150.061, 105.533, 100.405, 119.516, 137.943, 105.151, 126.273, 135.467, 112.122, 129.291,
    131.415, 120.487, 128.775, 127.296, 128.383, 127.505, 124.903, 134.124, 128.105, 124.016,
    137.528, 130.832, 122.435, 139.667, 134.133, 118.786, 141.432, 136.637, 114.151, 110.799,
    121.576, 132.513, 113.110, 125.281, 131.057, 118.161, 125.809, 127.982, 125.525, 124.452,
    124.354, 132.990, 124.007, 121.970, 137.818, 125.759, 121.465, 138.853, 128.319, 121.727,
    137.193, 129.598, 121.469, 134.802, 129.081, 120.608, 114.957, 122.764, 134.047, 116.766,
    123.442, 132.560, 122.166, 121.826, 128.869, 130.265, 120.288, 123.637, 137.765, 121.704,
    118.957, 141.006, 126.119, 116.922, 138.746, 130.377, 118.255, 132.901, 131.427, 122.173,
    126.624, 129.170, 127.101, 112.049, 122.783, 143.652, 115.127, 120.692, 140.102, 123.076,
    117.598, 133.566, 133.897, 116.913, 124.638, 142.590, 121.470, 115.963, 144.550, 129.959,
    111.308, 138.984, 137.377, 113.496, 129.104, 139.582, 122.468, 119.290, 136.715, 135.019,
    103.278, 122.039, 157.994, 108.939, 117.405, 150.689, 120.923, 113.366, 139.701, 135.839,
    114.316, 126.013, 146.818, 122.848, 112.954, 148.397, 136.139, 105.688, 140.423, 147.372,
    108.778, 127.417, 151.479, 122.845, 114.809, 148.870, 143.256,
];
const CONTRAST_S1: [u8; 189] = [
    76, 106, 132, 97, 127, 153, 118, 149, 174, 139, 170, 93, 160, 89, 114, 79, 110, 136, 100, 131,
    157, 122, 152, 76, 143, 173, 97, 114, 145, 171, 147, 178, 101, 78, 108, 134, 110, 141, 167,
    143, 174, 97, 176, 104, 130, 106, 137, 163, 139, 170, 93, 172, 100, 126, 153, 81, 107, 95, 126,
    152, 140, 170, 94, 82, 112, 138, 126, 157, 80, 170, 99, 124, 112, 143, 169, 157, 85, 111, 99,
    129, 155, 90, 120, 146, 146, 176, 100, 99, 130, 156, 155, 83, 109, 76, 78, 75, 178, 180, 177,
    118, 149, 175, 174, 103, 128, 128, 159, 82, 128, 159, 82, 94, 124, 150, 161, 89, 115, 126, 157,
    80, 92, 122, 148, 159, 87, 113, 124, 155, 78, 90, 120, 146, 157, 85, 111, 167, 95, 121, 144,
    175, 98, 121, 151, 177, 98, 128, 154, 177, 105, 131, 154, 82, 108, 130, 161, 84, 107, 138, 164,
    84, 115, 140, 104, 134, 160, 92, 123, 148, 80, 111, 137, 171, 99, 125, 160, 88, 114, 148, 179,
    102, 136, 167, 90, 125, 155, 79, 113, 144, 170,
];
const CONTRAST_S5: [u8; 189] = [
    120, 127, 127, 123, 130, 129, 125, 132, 132, 128, 135, 122, 131, 125, 124, 120, 128, 127, 123,
    130, 130, 126, 133, 119, 128, 136, 122, 125, 132, 131, 129, 136, 123, 120, 127, 127, 124, 131,
    131, 128, 136, 122, 133, 127, 126, 124, 131, 130, 128, 135, 122, 132, 126, 126, 130, 124, 123,
    122, 130, 129, 128, 135, 122, 121, 128, 127, 126, 133, 120, 132, 126, 126, 125, 132, 131, 130,
    124, 124, 123, 130, 129, 122, 129, 128, 129, 136, 122, 123, 130, 129, 130, 124, 124, 120, 124,
    119, 133, 136, 132, 125, 132, 132, 132, 127, 126, 127, 134, 120, 127, 134, 120, 122, 129, 129,
    131, 125, 124, 126, 133, 120, 122, 129, 129, 130, 125, 124, 126, 133, 120, 122, 129, 128, 130,
    125, 124, 131, 126, 125, 129, 136, 122, 126, 133, 132, 123, 130, 129, 133, 127, 126, 130, 124,
    123, 127, 134, 121, 124, 131, 130, 121, 128, 128, 124, 131, 130, 122, 129, 129, 121, 128, 127,
    132, 126, 126, 131, 125, 124, 129, 136, 123, 128, 135, 121, 126, 133, 120, 125, 132, 131,
];
const CONTRAST_S3_X255: [f32; 189] = [
    101.511, 118.695, 129.378, 112.111, 129.295, 139.978, 122.711, 139.895, 150.578, 133.311,
    150.495, 109.978, 143.911, 109.895, 120.578, 103.311, 120.495, 131.178, 113.911, 131.095,
    141.778, 124.511, 141.695, 101.178, 135.111, 152.295, 111.778, 120.911, 138.095, 148.778,
    137.311, 154.495, 113.978, 102.511, 119.695, 130.378, 118.911, 136.095, 146.778, 135.311,
    152.495, 111.978, 151.711, 117.695, 128.378, 116.911, 134.095, 144.778, 133.311, 150.495,
    109.978, 149.711, 115.695, 126.378, 140.311, 106.295, 116.978, 111.311, 128.495, 139.178,
    133.511, 150.695, 110.178, 104.511, 121.695, 132.378, 126.711, 143.895, 103.378, 148.911,
    114.895, 125.578, 119.911, 137.095, 147.778, 142.111, 108.095, 118.778, 113.111, 130.295,
    140.978, 108.511, 125.695, 136.378, 136.511, 153.695, 113.178, 113.311, 130.495, 141.178,
    141.311, 107.295, 117.978, 101.511, 104.495, 100.978, 152.511, 155.495, 151.978, 122.911,
    140.095, 150.778, 150.911, 116.895, 127.578, 127.711, 144.895, 104.378, 127.911, 145.095,
    104.578, 110.511, 127.695, 138.378, 144.311, 110.295, 120.978, 126.911, 144.095, 103.578,
    109.511, 126.695, 137.378, 143.311, 109.295, 119.978, 125.911, 143.095, 102.578, 108.511,
    125.695, 136.378, 142.311, 108.295, 118.978, 147.311, 113.295, 123.978, 135.711, 152.895,
    112.378, 124.111, 141.295, 151.978, 112.511, 129.695, 140.378, 152.111, 118.095, 128.778,
    140.511, 106.495, 117.178, 128.911, 146.095, 105.578, 117.311, 134.495, 145.178, 105.711,
    122.895, 133.578, 115.511, 132.695, 143.378, 109.711, 126.895, 137.578, 103.911, 121.095,
    131.778, 149.311, 115.295, 125.978, 143.511, 109.495, 120.178, 137.711, 154.895, 114.378,
    131.911, 149.095, 108.578, 126.111, 143.295, 102.778, 120.311, 137.495, 148.178,
];
const BRIGHTNESS_S1: [u8; 189] = [
    0, 83, 167, 59, 140, 220, 108, 181, 255, 176, 255, 49, 237, 30, 109, 10, 93, 176, 69, 149, 229,
    130, 211, 1, 179, 255, 57, 103, 179, 255, 182, 255, 66, 5, 89, 172, 96, 175, 254, 179, 255, 58,
    255, 67, 139, 85, 165, 244, 176, 255, 49, 255, 59, 134, 219, 10, 90, 55, 136, 216, 176, 255,
    50, 17, 99, 182, 142, 222, 13, 255, 55, 132, 100, 177, 255, 228, 20, 100, 65, 145, 225, 40,
    121, 202, 181, 255, 63, 66, 146, 226, 224, 15, 95, 25, 25, 25, 255, 255, 255, 109, 182, 255,
    255, 64, 137, 147, 227, 19, 148, 228, 20, 51, 131, 212, 239, 32, 111, 143, 223, 14, 45, 126,
    207, 234, 26, 106, 138, 218, 9, 40, 121, 202, 229, 21, 101, 254, 48, 127, 180, 255, 60, 113,
    184, 255, 62, 142, 222, 255, 68, 140, 220, 11, 91, 153, 233, 25, 88, 167, 246, 24, 106, 188,
    78, 157, 237, 46, 127, 208, 13, 96, 179, 255, 57, 133, 235, 28, 107, 183, 255, 67, 169, 248,
    42, 139, 219, 10, 101, 178, 255,
];
const BRIGHTNESS_S5: [u8; 189] = [
    0, 127, 255, 69, 162, 255, 108, 181, 255, 176, 255, 49, 255, 32, 117, 15, 135, 255, 77, 166,
    255, 157, 255, 1, 179, 255, 57, 103, 179, 255, 182, 255, 66, 8, 131, 255, 96, 175, 255, 179,
    255, 58, 255, 67, 139, 89, 172, 255, 176, 255, 49, 255, 59, 134, 255, 11, 105, 65, 160, 255,
    176, 255, 50, 24, 139, 255, 163, 255, 15, 255, 55, 132, 100, 177, 255, 255, 22, 111, 73, 164,
    255, 50, 152, 255, 181, 255, 63, 74, 164, 255, 255, 17, 108, 127, 127, 127, 255, 255, 255, 109,
    182, 255, 255, 64, 137, 165, 255, 21, 165, 255, 22, 61, 158, 255, 255, 34, 119, 163, 255, 16,
    56, 155, 255, 255, 29, 115, 161, 255, 10, 50, 152, 255, 255, 23, 112, 255, 48, 128, 180, 255,
    60, 113, 184, 255, 71, 163, 255, 255, 68, 140, 255, 13, 105, 167, 255, 28, 91, 173, 255, 32,
    143, 255, 84, 169, 255, 57, 156, 255, 19, 137, 255, 255, 57, 133, 255, 30, 116, 183, 255, 67,
    173, 255, 43, 161, 255, 11, 101, 178, 255,
];
const BRIGHTNESS_S3_X255: [f32; 189] = [
    0.000, 109.250, 218.500, 69.308, 162.154, 255.000, 108.992, 181.996, 255.000, 176.283, 255.000,
    49.891, 255.000, 32.476, 117.877, 13.560, 120.530, 227.500, 77.500, 166.250, 255.000, 157.661,
    255.000, 1.371, 179.247, 255.000, 57.615, 103.494, 179.247, 255.000, 182.580, 255.000, 66.300,
    7.602, 115.551, 223.500, 96.878, 175.939, 255.000, 179.562, 255.000, 58.437, 255.000, 67.052,
    139.183, 89.658, 172.329, 255.000, 176.283, 255.000, 49.891, 255.000, 59.253, 134.378, 255.000,
    11.830, 105.155, 65.419, 160.209, 255.000, 176.623, 255.000, 50.779, 22.309, 127.904, 233.500,
    163.096, 255.000, 15.533, 255.000, 55.949, 132.342, 100.256, 177.628, 255.000, 255.000, 22.611,
    111.798, 73.950, 164.475, 255.000, 50.127, 151.814, 253.500, 181.402, 255.000, 63.232, 74.851,
    164.925, 255.000, 255.000, 17.940, 108.920, 76.500, 76.500, 76.500, 255.000, 255.000, 255.000,
    109.578, 182.289, 255.000, 255.000, 64.008, 137.308, 165.371, 255.000, 21.460, 165.813,
    255.000, 22.611, 61.364, 158.182, 255.000, 255.000, 34.556, 119.159, 163.561, 255.000, 16.742,
    56.044, 155.522, 255.000, 255.000, 29.282, 115.909, 161.192, 255.000, 10.570, 50.127, 151.814,
    253.500, 255.000, 23.750, 112.500, 255.000, 48.996, 128.057, 180.186, 255.000, 60.062, 113.000,
    184.000, 255.000, 71.193, 163.096, 255.000, 255.000, 68.538, 140.099, 255.000, 13.077, 105.923,
    167.957, 255.000, 28.197, 91.154, 173.077, 255.000, 30.856, 135.178, 239.500, 84.198, 169.599,
    255.000, 57.131, 156.066, 255.000, 17.961, 124.231, 230.500, 255.000, 57.615, 133.368, 255.000,
    30.357, 116.571, 183.155, 255.000, 67.798, 173.812, 255.000, 43.453, 161.675, 255.000, 11.830,
    101.568, 178.284, 255.000,
];

/// The reference image: value (y, x, c) = (53 x + 97 y + 71 c + 29 x y) mod 256, except pixel
/// (x 4, y 3) black and (x 5, y 3) white.
fn reference_image() -> Image {
    let (w, h) = (9, 7);
    let mut img = Image::new(w, h, 3);
    for y in 0..h {
        for x in 0..w {
            for c in 0..3 {
                img.data[(y * w + x) * 3 + c] =
                    ((x * 53 + y * 97 + c * 71 + x * y * 29) % 256) as u8;
            }
        }
    }
    img.data[(3 * w + 4) * 3..][..3].fill(0);
    img.data[(3 * w + 5) * 3..][..3].fill(255);
    img
}

/// Channel 0 of `img` as a grey image.
fn grey(img: &Image) -> Image {
    Image {
        width: img.width,
        height: img.height,
        channels: 1,
        data: img.data.iter().step_by(img.channels).copied().collect(),
    }
}

/// A textured mid-grey scene: diagonal stripes between 60 and 179, channels offset by 10.
fn textured(w: usize, h: usize, channels: usize) -> Image {
    let mut img = Image::new(w, h, channels);
    for (i, v) in img.data.iter_mut().enumerate() {
        let (p, c) = (i / channels, i % channels);
        let (x, y) = (p % w, p / w);
        *v = (60 + (x * 7 + y * 13) % 120 + c * 10) as u8;
    }
    img
}

fn flat_f32(w: usize, h: usize, channels: usize, v: f32) -> FloatImage {
    FloatImage {
        width: w,
        height: h,
        channels,
        data: vec![v; w * h * channels],
    }
}

fn corruption(kind: Kind, severity: u8) -> Corruption {
    Corruption::new(kind, severity, 0, false).unwrap()
}

fn mean(v: &[f32]) -> f64 {
    v.iter().map(|&x| x as f64).sum::<f64>() / v.len() as f64
}

/// Every value of `got` is the ImageNet-C value or one above it (we round, it truncates).
fn assert_imagenet_c(got: &Image, want: &[u8], what: &str) {
    assert_eq!(got.data.len(), want.len(), "{what}");
    for (i, (&g, &w)) in got.data.iter().zip(want).enumerate() {
        assert!(
            g == w || g == w.saturating_add(1),
            "{what}: value {i}: ours {g}, ImageNet-C {w}"
        );
    }
}

/// The f32 path matches the reference float result to 0.01 / 255 (the literals carry 3
/// decimals; f32 arithmetic adds about 1e-5 relative).
fn assert_float_x255(got: &FloatImage, want: &[f32], what: &str) {
    assert_eq!(got.data.len(), want.len(), "{what}");
    for (i, (&g, &w)) in got.data.iter().zip(want).enumerate() {
        assert!(
            (g * 255.0 - w).abs() < 0.01,
            "{what}: value {i}: ours {}, reference {w}",
            g * 255.0
        );
    }
}

#[test]
fn gaussian_blur_matches_scikit_image() {
    let img = reference_image();
    for (s, want) in [(1, &BLUR_S1), (3, &BLUR_S3), (5, &BLUR_S5)] {
        let got = corruption(Kind::GaussianBlur, s).apply(&img, 0).unwrap();
        assert_imagenet_c(&got, want, &format!("blur {s}"));
    }
    let got = corruption(Kind::GaussianBlur, 2)
        .apply(&grey(&img), 0)
        .unwrap();
    assert_imagenet_c(&got, &BLUR_GREY_S2, "grey blur 2");
    let mut f = FloatImage::from_u8(&img);
    corruption(Kind::GaussianBlur, 2)
        .apply_f32(&mut f, 0)
        .unwrap();
    assert_float_x255(&f, &BLUR_S2_X255, "f32 blur 2");
}

#[test]
fn contrast_matches_imagenet_c() {
    let img = reference_image();
    for (s, want) in [(1, &CONTRAST_S1), (5, &CONTRAST_S5)] {
        let got = corruption(Kind::Contrast, s).apply(&img, 0).unwrap();
        assert_imagenet_c(&got, want, &format!("contrast {s}"));
    }
    let mut f = FloatImage::from_u8(&img);
    corruption(Kind::Contrast, 3).apply_f32(&mut f, 0).unwrap();
    assert_float_x255(&f, &CONTRAST_S3_X255, "f32 contrast 3");
}

#[test]
fn brightness_matches_imagenet_c() {
    let img = reference_image();
    for (s, want) in [(1, &BRIGHTNESS_S1), (5, &BRIGHTNESS_S5)] {
        let got = corruption(Kind::Brightness, s).apply(&img, 0).unwrap();
        assert_imagenet_c(&got, want, &format!("brightness {s}"));
    }
    let mut f = FloatImage::from_u8(&img);
    corruption(Kind::Brightness, 3)
        .apply_f32(&mut f, 0)
        .unwrap();
    assert_float_x255(&f, &BRIGHTNESS_S3_X255, "f32 brightness 3");
}

#[test]
fn grey_brightness_and_contrast_by_hand() {
    // Grey: V = x, so brightness 2 adds 0.2 * 255 = 51: 0 -> 51, 100 -> 151, 230 -> 255 (clip).
    let img = Image {
        width: 3,
        height: 1,
        channels: 1,
        data: vec![0, 100, 230],
    };
    let got = corruption(Kind::Brightness, 2).apply(&img, 0).unwrap();
    assert_eq!(got.data, [51, 151, 255]);
    // Contrast 1 (c = 0.4) around the mean m = 110: 110 + 0.4 (x - 110) = 66, 106, 158.
    let got = corruption(Kind::Contrast, 1).apply(&img, 0).unwrap();
    assert_eq!(got.data, [66, 106, 158]);
}

#[test]
fn severity_outside_one_to_five_is_an_error() {
    let img = textured(16, 8, 3);
    for kind in Kind::ALL {
        for s in [0, 6] {
            let e = Corruption::new(kind, s, 1, false).unwrap_err().to_string();
            assert!(e.contains(&format!("{kind} severity {s}")), "{e}");
            // Fields are public: `apply` checks too.
            let c = Corruption {
                kind,
                severity: s,
                seed: 1,
                fixed: false,
            };
            assert!(c.apply(&img, 0).is_err(), "{kind} {s}");
        }
    }
}

#[test]
fn bad_images_are_errors_not_panics() {
    let bad = [
        (Image::new(4, 4, 2), "1 or 3 channels"),
        (Image::new(4, 4, 4), "1 or 3 channels"),
        (Image::new(0, 4, 3), "empty"),
        (Image::new(4, 0, 1), "empty"),
        (
            Image {
                width: 4,
                height: 4,
                channels: 3,
                data: vec![0; 47],
            },
            "needs 48 values, has 47",
        ),
    ];
    for kind in Kind::ALL {
        for (img, msg) in &bad {
            let e = corruption(kind, 3).apply(img, 0).unwrap_err().to_string();
            assert!(e.contains(msg), "{kind}: {e}");
        }
    }
}

#[test]
fn tiny_images_survive_every_kind() {
    // 1 x 1 and 1 x 3 images, grey and RGB: kernels far wider than the image, polygons and
    // drops clipped.
    for (w, h, ch) in [(1, 1, 1), (1, 1, 3), (3, 1, 3), (1, 3, 1), (1, 3, 3)] {
        for kind in Kind::ALL {
            for s in 1..=5 {
                let out = corruption(kind, s).apply(&textured(w, h, ch), 0).unwrap();
                assert_eq!((out.width, out.height, out.channels), (w, h, ch));
                assert_eq!(out.data.len(), w * h * ch);
            }
        }
    }
}

#[test]
fn seeds_decide_the_random_layers() {
    for (kind, ch) in Kind::ALL.into_iter().flat_map(|k| [(k, 1), (k, 3)]) {
        let img = textured(64, 48, ch);
        let with = |seed| {
            Corruption::new(kind, 3, seed, false)
                .unwrap()
                .apply(&img, 0)
                .unwrap()
        };
        assert_eq!(with(11), with(11), "{kind} {ch}: same seed, same image");
        if kind.is_random() {
            assert_ne!(
                with(11),
                with(12),
                "{kind} {ch}: another seed, another image"
            );
        } else {
            assert_eq!(with(11), with(12), "{kind} {ch} ignores the seed");
        }
    }
}

#[test]
fn the_thread_count_does_not_change_the_result() {
    // Big enough that every parallel pass splits into several tasks.
    for (kind, ch) in Kind::ALL.into_iter().flat_map(|k| [(k, 1), (k, 3)]) {
        let img = textured(160, 120, ch);
        let c = Corruption::new(kind, 3, 4, false).unwrap();
        let on = |threads| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| c.apply(&img, 2).unwrap())
        };
        assert_eq!(on(1), on(3), "{kind} {ch}");
    }
}

#[test]
fn fixed_holds_the_random_layer_across_frames() {
    let img = textured(64, 48, 3);
    for kind in Kind::ALL.into_iter().filter(|k| k.is_random()) {
        let held = Corruption::new(kind, 4, 5, true).unwrap();
        assert_eq!(
            held.apply(&img, 0).unwrap(),
            held.apply(&img, 9).unwrap(),
            "{kind} fixed"
        );
        let fresh = Corruption::new(kind, 4, 5, false).unwrap();
        assert_ne!(
            fresh.apply(&img, 0).unwrap(),
            fresh.apply(&img, 9).unwrap(),
            "{kind} per frame"
        );
    }
}

#[test]
fn snow_never_darkens_and_brightens_on_average() {
    // out = clip(keep x + (1 - keep) max(x, 1.5 grey + .5) + flakes) >= x for every value
    // (up to f32 rounding of keep x + (1 - keep) x).
    for (s, ch) in (1..=5).flat_map(|s| [(s, 1), (s, 3)]) {
        let src = FloatImage::from_u8(&textured(128, 96, ch));
        let mut f = src.clone();
        Corruption::new(Kind::Snow, s, 3, false)
            .unwrap()
            .apply_f32(&mut f, 0)
            .unwrap();
        assert!(
            f.data.iter().zip(&src.data).all(|(o, i)| o + 1e-6 >= *i),
            "snow {s} darkened a pixel ({ch} channels)"
        );
        let gain = mean(&f.data) - mean(&src.data);
        assert!(gain > 0.05, "snow {s}, {ch} channels: mean up only {gain}");
    }
}

/// HLS lightness (max + min) / 2 of one pixel.
fn lightness(px: &[f32]) -> f32 {
    let hi = px.iter().fold(0.0f32, |a, &b| a.max(b));
    let lo = px.iter().fold(1.0f32, |a, &b| a.min(b));
    0.5 * (hi + lo)
}

#[test]
fn shadow_halves_lightness_in_the_lower_half_only() {
    let (w, h) = (128, 97);
    let src = FloatImage::from_u8(&textured(w, h, 3));
    for s in 1..=5 {
        let mut f = src.clone();
        Corruption::new(Kind::Shadow, s, 8, false)
            .unwrap()
            .apply_f32(&mut f, 0)
            .unwrap();
        let upper = (h / 2) * w * 3;
        assert_eq!(
            f.data[..upper],
            src.data[..upper],
            "shadow {s} touched the upper half"
        );
        let mut shaded = 0;
        for (o, i) in f.data[upper..]
            .chunks_exact(3)
            .zip(src.data[upper..].chunks_exact(3))
        {
            if o != i {
                shaded += 1;
                let (lo, li) = (lightness(o), lightness(i));
                assert!((lo - 0.5 * li).abs() < 1e-5, "shadow {s}: L {li} -> {lo}");
            }
        }
        let frac = shaded as f64 / (w * (h - h / 2)) as f64;
        assert!(
            frac > 0.01 && frac < 1.0,
            "shadow {s}: {frac} of the lower half shaded"
        );
    }
}

#[test]
fn rain_darkens_and_grows_with_severity() {
    let src = FloatImage::from_u8(&textured(256, 128, 3));
    let black = flat_f32(256, 128, 3, 0.0);
    let mut wet = 0;
    for s in 1..=5 {
        let c = Corruption::new(Kind::Rain, s, 2, false).unwrap();
        let mut f = src.clone();
        c.apply_f32(&mut f, 0).unwrap();
        assert!(
            mean(&f.data) < mean(&src.data) - 0.01,
            "rain {s} did not darken"
        );
        // On black, only the (blurred, darkened) streaks show, never brighter than the drop
        // colour 200/255, and more of them as the severity grows.
        let mut b = black.clone();
        c.apply_f32(&mut b, 0).unwrap();
        assert!(b.data.iter().all(|&v| v <= 200.0 / 255.0 + 1e-6));
        let n = b.data.iter().filter(|&&v| v > 0.0).count();
        assert!(n > wet, "rain {s}: {n} wet values, not more than {wet}");
        wet = n;
    }
}

/// E[Y] and sd(Y) for Y = x max(1 + c Z, 0), Z standard normal (x <= 1 / (1 + 15 c) never
/// reaches the upper clip), by Simpson's rule over z in [-12, 12].
fn clipped_speckle_moments(x: f64, c: f64) -> (f64, f64) {
    let n = 24_000;
    let dz = 24.0 / n as f64;
    let (mut m1, mut m2) = (0.0, 0.0);
    for i in 0..=n {
        let z = -12.0 + i as f64 * dz;
        let wgt = if i == 0 || i == n {
            1.0
        } else if i % 2 == 1 {
            4.0
        } else {
            2.0
        };
        let pdf = (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt();
        let y = x * (1.0 + c * z).max(0.0);
        m1 += wgt * pdf * y;
        m2 += wgt * pdf * y * y;
    }
    let (m1, m2) = (m1 * dz / 3.0, m2 * dz / 3.0);
    (m1, (m2 - m1 * m1).sqrt())
}

#[test]
fn speckle_has_the_imagenet_c_spread() {
    // Flat 0.1 grey, 256 x 512 = 131072 draws: the sample sd has a standard error of about
    // sd / sqrt(2n) = 0.2 %, the mean sd / sqrt(n) = 0.28 % of sd; we allow 1.5 % and 1.5 %
    // (more than 5 standard errors). Below severity 3, c <= 0.2 and the clip at 0 (z < -1/c)
    // is almost unreachable: sd = x c = 0.015, 0.02.
    let x = 0.1;
    for (s, c) in [(1, 0.15), (2, 0.2), (3, 0.35), (4, 0.45), (5, 0.6)] {
        let mut f = flat_f32(512, 256, 1, x as f32);
        Corruption::new(Kind::Multiplicative, s, 4, false)
            .unwrap()
            .apply_f32(&mut f, 0)
            .unwrap();
        let (m, sd) = clipped_speckle_moments(x, c);
        let got_m = mean(&f.data);
        let got_sd = (f
            .data
            .iter()
            .map(|&v| (v as f64 - got_m).powi(2))
            .sum::<f64>()
            / f.data.len() as f64)
            .sqrt();
        assert!(
            (got_sd / sd - 1.0).abs() < 0.015,
            "severity {s}: sd {got_sd}, expected {sd}"
        );
        assert!(
            (got_m - m).abs() < 0.015 * sd,
            "severity {s}: mean {got_m}, expected {m}"
        );
        if s <= 2 {
            assert!((sd / (x * c) - 1.0).abs() < 1e-3, "unclipped sd {sd}");
        }
    }
}

#[test]
fn blurs_keep_flat_images_flat() {
    // Every blur kernel sums to 1 and borders replicate, so a flat image stays flat.
    for kind in [Kind::GaussianBlur, Kind::Defocus, Kind::MotionBlur] {
        for s in 1..=5 {
            let mut f = flat_f32(40, 30, 3, 0.4);
            corruption(kind, s).apply_f32(&mut f, 3).unwrap();
            assert!(f.data.iter().all(|v| (v - 0.4).abs() < 1e-5), "{kind} {s}");
        }
    }
}

/// A black 61 x 61 grey image with one white pixel in the middle, blurred by `c`.
fn point_spread(c: &Corruption) -> FloatImage {
    let mut f = flat_f32(61, 61, 1, 0.0);
    f.data[30 * 61 + 30] = 1.0;
    c.apply_f32(&mut f, 0).unwrap();
    f
}

#[test]
fn defocus_spreads_a_point_over_a_disk() {
    // Severity 1: radius 3, so the lattice points with dx^2 + dy^2 <= 9 number
    // 7 (dy = 0) + 2 * 5 (dy = +-1) + 2 * 5 (+-2) + 2 * 1 (+-3) = 29, each 1/29. The 3-tap
    // anti-aliasing Gaussian has sigma 0.1: side weights e^-50, nothing.
    let f = point_spread(&corruption(Kind::Defocus, 1));
    for y in 0..61 {
        for x in 0..61 {
            let (dx, dy) = (x as f32 - 30.0, y as f32 - 30.0);
            let want = if dx * dx + dy * dy <= 9.0 {
                1.0 / 29.0
            } else {
                0.0
            };
            assert!((f.data[y * 61 + x] - want).abs() < 1e-6, "({x},{y})");
        }
    }
    // Severity 5: radius 10, then a 5 x 5 (separable, sigma 0.5) blur: the mass stays 1 and
    // within the disk grown by the square's half-diagonal, radius 10 + 2 sqrt 2 (^2 < 164.6).
    let f = point_spread(&corruption(Kind::Defocus, 5));
    assert!((f.data.iter().sum::<f32>() - 1.0).abs() < 1e-4);
    for (i, &v) in f.data.iter().enumerate() {
        let (dx, dy) = ((i % 61) as f32 - 30.0, (i / 61) as f32 - 30.0);
        assert!(v == 0.0 || dx * dx + dy * dy <= 164.6, "({dx},{dy}) {v}");
    }
}

#[test]
fn motion_blur_smears_a_point_along_a_line() {
    // Severity 1: ImageMagick radius 10 -> 21 taps at distances 0..=20 on one side, angle in
    // [-45, 45] degrees: the mass stays 1 and lies on at most 21 pixels within 20.5 pixels,
    // all on one side (dx <= 0, since out(p) gathers from p + offset) and |dy| <= |dx| + 1.
    for seed in 0..5 {
        let f = point_spread(&Corruption::new(Kind::MotionBlur, 1, seed, false).unwrap());
        assert!((f.data.iter().sum::<f32>() - 1.0).abs() < 1e-5);
        let lit: Vec<(f32, f32)> = (0..61 * 61)
            .filter(|&i| f.data[i] > 0.0)
            .map(|i| ((i % 61) as f32 - 30.0, (i / 61) as f32 - 30.0))
            .collect();
        assert!(lit.len() > 10 && lit.len() <= 21, "{} pixels", lit.len());
        for (dx, dy) in lit {
            assert!(
                dx <= 0.0 && dy.abs() <= dx.abs() + 1.0 && dx.hypot(dy) <= 20.5,
                "({dx},{dy})"
            );
        }
    }
}

#[test]
fn kind_names_round_trip() {
    let names = [
        "multiplicative",
        "blur",
        "rain",
        "snow",
        "shadow",
        "brightness",
        "contrast",
        "defocus",
        "motion",
    ];
    for (kind, name) in Kind::ALL.into_iter().zip(names) {
        assert_eq!(kind.to_string(), name);
        assert_eq!(name.parse::<Kind>().unwrap(), kind);
    }
    let e = "fog".parse::<Kind>().unwrap_err().to_string();
    assert!(e.contains("'fog'") && e.contains("motion"), "{e}");
    assert_eq!(corruption(Kind::Snow, 4).to_string(), "snow:4");
}

#[test]
fn corrupt_png_writes_the_corrupted_frame() {
    let dir = std::env::temp_dir().join(format!("ulvio-corrupt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (inp, out) = (dir.join("in.png"), dir.join("out.png"));
    let img = textured(40, 20, 3);
    write_png(&inp, &img).unwrap();
    let c = Corruption::new(Kind::Rain, 3, 9, false).unwrap();
    corrupt_png(&inp, &out, &c).unwrap();
    assert_eq!(read_png(&out).unwrap(), c.apply(&img, 0).unwrap());
    let e = corrupt_png(&dir.join("missing.png"), &out, &c)
        .unwrap_err()
        .to_string();
    assert!(e.contains("missing.png"), "{e}");
    std::fs::write(&inp, [0u8; 10]).unwrap();
    let e = corrupt_png(&inp, &out, &c).unwrap_err().to_string();
    assert!(e.contains("in.png"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

/// Times every kind on a 256 x 512 RGB frame (median of 31 frames; the f32 path excludes the
/// copy of the input): `cargo test --release -p ulvio-datasets --test corrupt -- --ignored
/// --nocapture timing` (`RAYON_NUM_THREADS=1` for one core; `ULVIO_KINDS=blur,snow` to pick).
#[test]
#[ignore]
fn timing() {
    let img = textured(512, 256, 3);
    let src = FloatImage::from_u8(&img);
    let median = |mut t: Vec<f64>| {
        t.sort_by(f64::total_cmp);
        t[t.len() / 2]
    };
    let pick = std::env::var("ULVIO_KINDS").unwrap_or_default();
    for kind in Kind::ALL {
        if !pick.is_empty() && !pick.split(',').any(|k| k == kind.name()) {
            continue;
        }
        for s in [1, 3, 5] {
            let c = Corruption::new(kind, s, 1, false).unwrap();
            let (mut tf, mut tu) = (Vec::new(), Vec::new());
            for frame in 0..31 {
                let mut f = src.clone();
                let t = std::time::Instant::now();
                c.apply_f32(&mut f, frame).unwrap();
                tf.push(t.elapsed().as_secs_f64() * 1e3);
                std::hint::black_box(&f);
                let t = std::time::Instant::now();
                std::hint::black_box(c.apply(&img, frame).unwrap());
                tu.push(t.elapsed().as_secs_f64() * 1e3);
            }
            let (f, u) = (median(tf), median(tu));
            println!("{kind:>14} {s}: f32 {f:5.2} ms, u8 {u:5.2} ms");
        }
    }
}
