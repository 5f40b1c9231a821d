//! Resizing as PIL does and the network's input layout, for [`Image`]s: the implementation is
//! `vio_data::frame` (shared with the model, which resizes camera frames itself); these wrap
//! it for the loaders' owned images.

use crate::error::{DataError, Result};
use crate::image::Image;
use vio_data::{Frame, PixelFormat};

/// `img` resized to `w x h` exactly as Pillow's `Image.resize((w, h), Image.BILINEAR)` does
/// for 8-bit images (any channel count, each channel on its own; see
/// [`vio_data::frame::Resizer::resize`]). An image whose data length disagrees with its size is
/// read as if padded with zeros (or cut) to the right length.
pub fn resize_bilinear_antialias(img: &Image, w: usize, h: usize) -> Image {
    let (iw, ih, ch) = (img.width, img.height, img.channels);
    let n = iw * ih * ch;
    let fixed;
    let mut data: &[u8] = &img.data;
    if data.len() != n {
        let mut d = img.data.clone();
        d.resize(n, 0);
        fixed = d;
        data = &fixed;
    }
    Image {
        width: w,
        height: h,
        channels: ch,
        // The length was made to fit, which is all resizing checks.
        data: vio_data::frame::resize(data, (iw, ih, ch), (w, h)).unwrap_or_default(),
    }
}

/// The image as a [`Frame`] (1 or 3 channels).
pub fn as_frame(img: &Image) -> Result<Frame<'_>> {
    let format = match img.channels {
        1 => PixelFormat::Grey8,
        3 => PixelFormat::Rgb8,
        c => {
            return Err(DataError::Invalid(format!(
                "a {c}-channel image is not a frame"
            )))
        }
    };
    Frame::new(img.width, img.height, format, &img.data)
        .map_err(|e| DataError::Invalid(e.to_string()))
}

/// Writes `img` as the network reads a frame of its own size: CHW floats `v/255 - 0.5`, R, G,
/// B planes (a grey image fills all three). `out` must hold `3 * height * width` values.
pub fn to_network_input(img: &Image, out: &mut [f32]) -> Result<()> {
    vio_data::frame::to_network(&as_frame(img)?, (img.height, img.width), out)
        .map_err(|e| DataError::Invalid(format!("network input: {e}")))
}
