//! The procedural weather: snow (ImageNet-C's recipe), rain streaks and polygon shadows
//! (Albumentations' RandomRain and RandomShadow recipes), on HWC-interleaved f32 images.

use super::filter::{box_kernel, convolve, give, motion_taps, separable, take};
use super::photometric::scale_lightness;
use super::{normals4, FloatImage};
use rayon::prelude::*;
use tensor::dropout::SplitMix64;

/// ImageNet-C `snow` parameters per severity: noise mean and spread, zoom (flake size in
/// pixels), threshold (density), motion-blur radius and sigma, and the weight kept of the
/// original image in the whitening blend.
const SNOW: [(f32, f32, f32, f32, f32, f32, f32); 5] = [
    (0.1, 0.3, 3.0, 0.5, 10.0, 4.0, 0.8),
    (0.2, 0.3, 2.0, 0.5, 12.0, 4.0, 0.7),
    (0.55, 0.3, 4.0, 0.9, 12.0, 8.0, 0.7),
    (0.55, 0.3, 4.5, 0.85, 12.0, 8.0, 0.65),
    (0.55, 0.3, 2.5, 0.85, 12.0, 12.0, 0.55),
];

/// Snow as ImageNet-C makes it: normal noise on a grid `zoom` pixels apart, bilinearly
/// upsampled, thresholded into flakes and motion-blurred along an angle in [-135, -45] degrees
/// (falling); the image is whitened with `max(x, 1.5 grey + 0.5)` and the layer is added twice
/// (as is and rotated by 180 degrees). Never darkens a pixel.
pub(crate) fn snow(img: &mut FloatImage, severity: usize, rng: &mut SplitMix64) {
    let (loc, scale, zoom, thr, radius, sigma, keep) = SNOW[severity - 1];
    let (w, h, ch) = (img.width, img.height, img.channels);
    let mut layer = snow_layer(w, h, loc, scale, zoom, thr, rng);
    let angle = -135.0 + 90.0 * rng.uniform();
    convolve(&mut layer, w, h, 1, &motion_taps(radius, sigma, angle));
    let fl = &layer;
    img.data
        .par_chunks_mut(w * ch)
        .enumerate()
        .for_each(|(y, row)| {
            // The layer as is plus rotated by 180 degrees: row h-1-y read backwards.
            let (a, b) = (&fl[y * w..][..w], &fl[(h - 1 - y) * w..][..w]);
            match ch {
                3 => whiten::<3>(row, a, b, keep),
                _ => whiten::<1>(row, a, b, keep),
            }
        });
    give(layer);
}

/// One row of snow's blend: `max(x, 1.5 grey + 0.5)` weighted `1 - keep`, plus the flakes
/// `a[x] + b[w - 1 - x]`.
fn whiten<const CH: usize>(row: &mut [f32], a: &[f32], b: &[f32], keep: f32) {
    for ((px, &fa), &fb) in row.chunks_exact_mut(CH).zip(a).zip(b.iter().rev()) {
        let grey = if CH == 3 {
            0.299 * px[0] + 0.587 * px[1] + 0.114 * px[2]
        } else {
            px[0]
        };
        let white = 1.5 * grey + 0.5;
        let flakes = fa + fb;
        for x in px.iter_mut() {
            *x = (keep * *x + (1.0 - keep) * x.max(white) + flakes).clamp(0.0, 1.0);
        }
    }
}

/// Rows of the flake layer per parallel task.
const SNOW_ROWS: usize = 16;

/// The unblurred flake layer: `N(loc, scale)` on a grid spaced `zoom` pixels, bilinear in
/// between (scipy's order-1 zoom), values below `thr` dropped, clipped to [0, 1].
fn snow_layer(
    w: usize,
    h: usize,
    loc: f32,
    scale: f32,
    zoom: f32,
    thr: f32,
    rng: &mut SplitMix64,
) -> Vec<f32> {
    let gw = (w as f32 / zoom).ceil() as usize + 2;
    let gh = (h as f32 / zoom).ceil() as usize + 2;
    let mut grid = vec![0.0f32; gw * gh];
    for quad in grid.chunks_mut(4) {
        quad.iter_mut()
            .zip(normals4(rng))
            .for_each(|(g, z)| *g = loc + scale * z);
    }
    // Column x samples the grid between columns x0 and x0 + 1 at fraction fx.
    let cols: Vec<(usize, f32)> = (0..w)
        .map(|x| {
            let g = x as f32 / zoom;
            (g as usize, g.fract())
        })
        .collect();
    let mut layer = take(w * h);
    // Rows in parallel, in bands so each task reuses its interpolated grid line buffer.
    layer
        .par_chunks_mut(w * SNOW_ROWS)
        .enumerate()
        .for_each(|(b, band)| {
            let mut line = vec![0.0f32; gw];
            for (r, row) in band.chunks_exact_mut(w).enumerate() {
                let gy = (b * SNOW_ROWS + r) as f32 / zoom;
                let (y0, fy) = (gy as usize, gy.fract());
                let (g0, g1) = (&grid[y0 * gw..][..gw], &grid[(y0 + 1) * gw..][..gw]);
                for ((l, a), b) in line.iter_mut().zip(g0).zip(g1) {
                    *l = a + fy * (b - a);
                }
                for (v, &(x0, fx)) in row.iter_mut().zip(&cols) {
                    let s = line[x0] + fx * (line[x0 + 1] - line[x0]);
                    *v = if s < thr { 0.0 } else { s.min(1.0) };
                }
            }
        });
    layer
}

/// Rain per severity: pixels per drop (density), the longest streak in pixels, and the factor
/// the HSV value (and so every channel) is multiplied by. Albumentations' default is one
/// 20-pixel drop per 600 pixels and 0.7.
const RAIN: [(f32, f32, f32); 5] = [
    (1500.0, 10.0, 0.9),
    (1000.0, 15.0, 0.85),
    (800.0, 20.0, 0.8),
    (600.0, 25.0, 0.75),
    (450.0, 30.0, 0.7),
];

/// Albumentations' drop colour (200, 200, 200).
const DROP: f32 = 200.0 / 255.0;

/// Rain: one-pixel grey streaks (lengths between half and all of the severity's maximum,
/// all slanted by one random slope in [-0.5, 0.5] pixels per row), a 3 x 3 box blur ("rainy
/// views are blurry") and a darkening, as Albumentations' RandomRain.
pub(crate) fn rain(img: &mut FloatImage, severity: usize, rng: &mut SplitMix64) {
    let (per_drop, max_len, darken) = RAIN[severity - 1];
    let (w, h, ch) = (img.width, img.height, img.channels);
    let drops = ((w * h) as f32 / per_drop).round() as usize;
    let slant = rng.uniform() - 0.5;
    for _ in 0..drops {
        let len = max_len * (0.5 + 0.5 * rng.uniform());
        // Streaks may start above the image so the top rows get rain too.
        let x0 = rng.uniform() * w as f32;
        let y0 = (rng.uniform() * (h as f32 + len) - len).round() as isize;
        for t in 0..len.round() as isize {
            let (y, x) = (y0 + t, (x0 + slant * t as f32).floor() as isize);
            if (0..h as isize).contains(&y) && (0..w as isize).contains(&x) {
                let i = (y as usize * w + x as usize) * ch;
                img.data[i..i + ch].fill(DROP);
            }
        }
    }
    separable(&mut img.data, w, h, ch, &box_kernel(3));
    img.data.par_chunks_mut(w * ch).for_each(|r| {
        r.iter_mut()
            .for_each(|v| *v = (*v * darken).clamp(0.0, 1.0))
    });
}

/// Shadows per severity: the number of polygons and their size (x radius as a fraction of
/// half the width, y radius as a fraction of half the height).
const SHADOW: [(usize, f32); 5] = [(1, 0.3), (1, 0.4), (2, 0.45), (2, 0.55), (3, 0.65)];

/// Vertices per shadow polygon (Albumentations' `shadow_dimension`).
const VERTICES: usize = 5;

/// Shadows as Albumentations' RandomShadow: random 5-gons inside the lower half of the image
/// (its default region of interest), their union's HLS lightness halved. The polygons are
/// star-shaped around a random centre (vertex angles sorted), so they never self-intersect.
pub(crate) fn shadow(img: &mut FloatImage, severity: usize, rng: &mut SplitMix64) {
    let (count, size) = SHADOW[severity - 1];
    let (w, h, ch) = (img.width, img.height, img.channels);
    let top = (h / 2) as f32;
    let mut mask = vec![false; w * h];
    for _ in 0..count {
        let (cx, cy) = (
            rng.uniform() * w as f32,
            top + rng.uniform() * (h as f32 - top),
        );
        let (rx, ry) = (size * w as f32 / 2.0, size * h as f32 / 2.0);
        let poly: Vec<(f32, f32)> = (0..VERTICES)
            .map(|i| {
                let a = std::f32::consts::TAU * (i as f32 + rng.uniform()) / VERTICES as f32;
                let r = 0.5 + 0.5 * rng.uniform();
                let x = (cx + r * rx * a.cos()).clamp(0.0, w as f32);
                let y = (cy + r * ry * a.sin()).clamp(top, h as f32);
                (x, y)
            })
            .collect();
        fill_polygon(&mut mask, w, h, &poly);
    }
    for (px, _) in img.data.chunks_exact_mut(ch).zip(&mask).filter(|(_, &m)| m) {
        scale_lightness(px, 0.5);
    }
}

/// Marks the pixels whose centres lie inside `poly` (even-odd rule, scanline fill).
fn fill_polygon(mask: &mut [bool], w: usize, h: usize, poly: &[(f32, f32)]) {
    let mut xs: Vec<f32> = Vec::with_capacity(poly.len());
    for (y, row) in mask.chunks_exact_mut(w).enumerate().take(h) {
        let yc = y as f32 + 0.5;
        xs.clear();
        for (i, &(x1, y1)) in poly.iter().enumerate() {
            let (x2, y2) = poly[(i + 1) % poly.len()];
            if (y1 <= yc) != (y2 <= yc) {
                xs.push(x1 + (yc - y1) * (x2 - x1) / (y2 - y1));
            }
        }
        xs.sort_by(f32::total_cmp);
        for span in xs.chunks_exact(2) {
            // Pixel x is inside when span[0] <= x + 0.5 < span[1].
            let a = (span[0] - 0.5).ceil().clamp(0.0, w as f32) as usize;
            let b = (span[1] - 0.5).ceil().clamp(0.0, w as f32) as usize;
            row[a..b.max(a)].fill(true);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polygon_fill_by_hand() {
        // The square (1,1)-(3,1)-(3,3)-(1,3) holds the centres of pixels (1..3, 1..3).
        let mut m = vec![false; 25];
        fill_polygon(
            &mut m,
            5,
            5,
            &[(1.0, 1.0), (3.0, 1.0), (3.0, 3.0), (1.0, 3.0)],
        );
        let inside: Vec<usize> = (0..25).filter(|&i| m[i]).collect();
        assert_eq!(inside, [6, 7, 11, 12]);
        // Triangle (0,0) (4,0) (0,4): centre (x+.5, y+.5) inside iff x + y + 1 < 4.
        let mut m = vec![false; 25];
        fill_polygon(&mut m, 5, 5, &[(0.0, 0.0), (4.0, 0.0), (0.0, 4.0)]);
        for y in 0..5 {
            for x in 0..5 {
                assert_eq!(m[y * 5 + x], x + y < 3, "({x},{y})");
            }
        }
    }
}
