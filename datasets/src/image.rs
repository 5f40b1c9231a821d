//! 8-bit images in memory and as PNG files.

use crate::error::{DataError, Result};
use std::path::Path;

/// An 8-bit image, row-major, channels interleaved (1 grey or 3 RGB).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Image {
    /// Columns, in pixels.
    pub width: usize,
    /// Rows, in pixels.
    pub height: usize,
    /// Values per pixel: 1 (grey) or 3 (RGB).
    pub channels: usize,
    /// `width * height * channels` bytes, row by row from the top, channels interleaved.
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

/// Largest side a PNG frame may claim, in pixels (camera frames are far smaller: KITTI's are
/// 1241 x 376, EuRoC's 752 x 480).
pub const MAX_PNG_SIDE: usize = 16_384;
/// Most pixels a PNG frame may claim (64 Mi: 192 MiB as 8-bit RGB).
pub const MAX_PNG_PIXELS: usize = 64 << 20;
/// Deflate expands at most 1032:1, so no PNG decodes to more than this many bytes per byte
/// of file (plus a little for the filter bytes of tiny images).
const MAX_INFLATE_RATIO: usize = 1032;

/// Reads a PNG (grey, grey+alpha, RGB or RGBA, 8 or 16 bit, palette) as grey or RGB 8-bit;
/// alpha is dropped, 16-bit values keep their high byte. Refuses, before allocating for them,
/// images larger than [`MAX_PNG_SIDE`] or [`MAX_PNG_PIXELS`] and sizes the file's bytes
/// cannot hold.
pub fn read_png(path: &Path) -> Result<Image> {
    let file = std::fs::File::open(path).map_err(|e| DataError::io(path, e))?;
    decode_png(std::io::BufReader::new(file), path)
}

/// Decodes PNG bytes from `r` as [`read_png`] does; `path` names them in errors.
pub fn decode_png(mut r: impl std::io::BufRead + std::io::Seek, path: &Path) -> Result<Image> {
    let refuse = |msg: String| DataError::parse(path, None, msg);
    let start = r.stream_position().map_err(|e| DataError::io(path, e))?;
    let bytes = r
        .seek(std::io::SeekFrom::End(0))
        .map_err(|e| DataError::io(path, e))?
        - start;
    let bad = |e: png::DecodingError| match e {
        png::DecodingError::LimitsExceeded => refuse(format!(
            "PNG claims more pixels than its {bytes} bytes can hold (or than {MAX_PNG_PIXELS})"
        )),
        e => refuse(format!("not a readable PNG: {e}")),
    };
    r.seek(std::io::SeekFrom::Start(start))
        .map_err(|e| DataError::io(path, e))?;
    // What the file's bytes could possibly decode to bounds every allocation of the decoder.
    let most = (bytes as usize).saturating_mul(MAX_INFLATE_RATIO) + (1 << 16);
    let mut dec = png::Decoder::new_with_limits(
        r,
        png::Limits {
            bytes: most.min(1 << 30),
        },
    );
    dec.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = dec.read_info().map_err(bad)?;
    let info = reader.info();
    let (w, h) = (info.width as usize, info.height as usize);
    if w > MAX_PNG_SIDE || h > MAX_PNG_SIDE || w * h > MAX_PNG_PIXELS {
        return Err(refuse(format!(
            "PNG of {w} x {h} pixels: frames are limited to {MAX_PNG_SIDE} a side and \
             {MAX_PNG_PIXELS} pixels"
        )));
    }
    // The png crate indexes past a palette whose length is not whole entries, or whose
    // transparency table is longer than it (a panic, not an error): check first.
    if info.color_type == png::ColorType::Indexed {
        let entries = info.palette.as_ref().map_or(0, |p| p.len());
        let trns = info.trns.as_ref().map_or(0, |t| t.len());
        if entries == 0 || entries % 3 != 0 || entries > 768 || trns > entries / 3 {
            return Err(refuse(format!(
                "PNG palette of {entries} bytes with {trns} transparency entries"
            )));
        }
    }
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| refuse("PNG too large".into()))?;
    // Filtered scanlines are at least the size of the raw ones.
    let raw = reader.info().raw_bytes();
    if raw > most {
        return Err(refuse(format!(
            "PNG claims {w} x {h} pixels ({raw} bytes), more pixels than its {bytes} bytes can hold"
        )));
    }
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

    /// A PNG file of chunks (type, data), CRCs computed.
    fn png_file(chunks: &[(&[u8; 4], Vec<u8>)]) -> Vec<u8> {
        let mut f = b"\x89PNG\r\n\x1a\n".to_vec();
        for (ty, data) in chunks {
            f.extend((data.len() as u32).to_be_bytes());
            let mut crc = flate2::Crc::new();
            crc.update(*ty);
            crc.update(data);
            f.extend(*ty);
            f.extend(data);
            f.extend(crc.sum().to_be_bytes());
        }
        f
    }

    fn ihdr(w: u32, h: u32, colour: u8) -> (&'static [u8; 4], Vec<u8>) {
        let mut d = w.to_be_bytes().to_vec();
        d.extend(h.to_be_bytes());
        d.extend([8, colour, 0, 0, 0]);
        (b"IHDR", d)
    }

    /// zlib of `n` zero bytes.
    fn zeros(n: usize) -> Vec<u8> {
        use std::io::Write;
        let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::best());
        z.write_all(&vec![0; n]).unwrap();
        z.finish().unwrap()
    }

    fn decode(bytes: &[u8]) -> Result<Image> {
        decode_png(std::io::Cursor::new(bytes), Path::new("crafted.png"))
    }

    #[test]
    fn crafted_pngs_are_errors_without_big_allocations() {
        // Found by fuzzing: headers claiming 60000^2 and 100000^2 pixels with a few bytes of
        // data, a valid all-zero 16k x 16k image of 1 MB.
        for (w, h) in [(60_000, 60_000), (100_000, 100_000), (16_384, 16_384)] {
            let f = png_file(&[ihdr(w, h, 2), (b"IDAT", zeros(1000)), (b"IEND", vec![])]);
            let e = decode(&f).unwrap_err().to_string();
            assert!(
                e.contains("crafted.png") && e.contains("pixels"),
                "{w}: {e}"
            );
        }
        // Within the limits, but more than the file's bytes could inflate to.
        let f = png_file(&[ihdr(8000, 8000, 2), (b"IDAT", zeros(10)), (b"IEND", vec![])]);
        let e = decode(&f).unwrap_err().to_string();
        assert!(e.contains("can hold"), "{e}");
        // Palettes the png crate would index past: 4 bytes (not whole entries), and a
        // transparency table longer than the palette.
        for (plte, trns) in [(vec![1, 2, 3, 4], None), (vec![9; 6], Some(vec![0; 5]))] {
            let mut c = vec![ihdr(2, 2, 3), (b"PLTE", plte)];
            if let Some(t) = trns {
                c.push((b"tRNS", t));
            }
            c.extend([(b"IDAT", zeros(6)), (b"IEND", vec![])]);
            let e = decode(&png_file(&c)).unwrap_err().to_string();
            assert!(e.contains("palette"), "{e}");
        }
        // A well-formed palette image still reads: 2 x 2 of entry 0 (red).
        let f = png_file(&[
            ihdr(2, 2, 3),
            (b"PLTE", vec![255, 0, 0, 0, 255, 0]),
            (b"IDAT", zeros(6)),
            (b"IEND", vec![]),
        ]);
        assert_eq!(decode(&f).unwrap().data, [255, 0, 0].repeat(4));
    }
}
