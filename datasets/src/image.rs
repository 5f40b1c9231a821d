//! 8-bit images in memory and as PNG files.

use crate::error::{DataError, Result};
use std::path::Path;

/// An 8-bit image, row-major, channels interleaved (1 grey or 3 RGB).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Image {
    pub width: usize,
    pub height: usize,
    pub channels: usize,
    pub data: Vec<u8>,
}

impl Image {
    /// A black image.
    pub fn new(width: usize, height: usize, channels: usize) -> Self {
        Image {
            width,
            height,
            channels,
            data: vec![0; width * height * channels],
        }
    }

    /// The same image with 3 channels (grey copied to R, G and B).
    pub fn to_rgb(&self) -> Image {
        if self.channels == 3 {
            return self.clone();
        }
        Image {
            width: self.width,
            height: self.height,
            channels: 3,
            data: self.data.iter().flat_map(|&v| [v, v, v]).collect(),
        }
    }
}

/// Reads a PNG (grey, grey+alpha, RGB or RGBA, 8 or 16 bit, palette) as grey or RGB 8-bit;
/// alpha is dropped, 16-bit values keep their high byte.
pub fn read_png(path: &Path) -> Result<Image> {
    let file = std::fs::File::open(path).map_err(|e| DataError::io(path, e))?;
    decode_png(std::io::BufReader::new(file), path)
}

/// Decodes PNG bytes from `r`; `path` names them in errors.
pub fn decode_png(r: impl std::io::BufRead + std::io::Seek, path: &Path) -> Result<Image> {
    let bad =
        |e: png::DecodingError| DataError::parse(path, None, format!("not a readable PNG: {e}"));
    let mut dec = png::Decoder::new(r);
    dec.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = dec.read_info().map_err(bad)?;
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| DataError::parse(path, None, "PNG too large"))?;
    let mut buf = vec![0; size];
    let info = reader.next_frame(&mut buf).map_err(bad)?;
    buf.truncate(info.buffer_size());
    let (w, h) = (info.width as usize, info.height as usize);
    let data = match info.color_type {
        png::ColorType::Grayscale => {
            return Ok(Image {
                width: w,
                height: h,
                channels: 1,
                data: buf,
            })
        }
        png::ColorType::GrayscaleAlpha => {
            return Ok(Image {
                width: w,
                height: h,
                channels: 1,
                data: buf.chunks_exact(2).map(|p| p[0]).collect(),
            })
        }
        png::ColorType::Rgb => buf,
        png::ColorType::Rgba => buf
            .chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect(),
        png::ColorType::Indexed => {
            return Err(DataError::parse(path, None, "palette PNG was not expanded"))
        }
    };
    Ok(Image {
        width: w,
        height: h,
        channels: 3,
        data,
    })
}

/// Writes `img` as an 8-bit grey or RGB PNG.
pub fn write_png(path: &Path, img: &Image) -> Result<()> {
    let file = std::fs::File::create(path).map_err(|e| DataError::io(path, e))?;
    let mut enc = png::Encoder::new(
        std::io::BufWriter::new(file),
        img.width as u32,
        img.height as u32,
    );
    enc.set_color(match img.channels {
        1 => png::ColorType::Grayscale,
        3 => png::ColorType::Rgb,
        c => {
            return Err(DataError::Invalid(format!(
                "{}: cannot write a {c}-channel image",
                path.display()
            )))
        }
    });
    enc.set_depth(png::BitDepth::Eight);
    let fail = |e: png::EncodingError| DataError::Invalid(format!("{}: {e}", path.display()));
    let mut w = enc.write_header().map_err(fail)?;
    w.write_image_data(&img.data).map_err(fail)?;
    w.finish().map_err(fail)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn png_round_trip_rgb_and_grey() {
        let dir = std::env::temp_dir().join(format!("ulvio-png-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for ch in [1, 3] {
            let mut img = Image::new(7, 5, ch);
            img.data
                .iter_mut()
                .enumerate()
                .for_each(|(i, v)| *v = (i * 37 % 256) as u8);
            let p = dir.join(format!("x{ch}.png"));
            write_png(&p, &img).unwrap();
            assert_eq!(read_png(&p).unwrap(), img);
        }
        let bad = dir.join("bad.png");
        std::fs::write(&bad, b"\x89PNG\r\n\x1a\nnot really").unwrap();
        let e = read_png(&bad).unwrap_err().to_string();
        assert!(e.contains("bad.png"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
