//! Reading images the way OpenCV's `imread` does (EXIF orientation applied) and writing
//! annotated images without ever leaving a half-written file.
//!
//! A truncated or corrupt file is an error, never a partly gray picture: the `image` crate's
//! JPEG decoder fills a missing end silently, so a JPEG must reach its end-of-image marker
//! (`FF D9`) after its last scan, and a PNG its `IEND` chunk, before it is decoded.

use std::io::Cursor;
use std::path::{Path, PathBuf};

use image::{ImageDecoder, RgbImage};

use crate::error::{Error, Result};

/// Where a JPEG's marker structure ends early: `None` when it reaches its end-of-image
/// marker after the last scan, else the reason. Bytes after the EOI (some cameras append
/// data) are allowed.
fn jpeg_incomplete(data: &[u8]) -> Option<String> {
    if !data.starts_with(&[0xFF, 0xD8]) {
        return Some("no start-of-image marker".to_string());
    }
    let mut i = 2;
    loop {
        // The next marker: 0xFF (and fill bytes) then its code; stray bytes are skipped as decoders do.
        while i < data.len() && data[i] != 0xFF {
            i += 1;
        }
        while i < data.len() && data[i] == 0xFF {
            i += 1;
        }
        let Some(&marker) = data.get(i) else {
            return Some(format!("the data ends at byte {} before the end-of-image marker (FF D9)", data.len()));
        };
        i += 1;
        match marker {
            0xD9 => return None,
            0x01 | 0xD0..=0xD8 => continue,
            _ => {}
        }
        let Some(len) = data.get(i..i + 2).map(|b| u16::from_be_bytes([b[0], b[1]]) as usize) else {
            return Some(format!("the data ends at byte {} inside a segment header", data.len()));
        };
        if len < 2 || i + len > data.len() {
            return Some(format!(
                "segment FF {marker:02X} at byte {} needs {len} bytes, the file ends at byte {}",
                i - 2,
                data.len()
            ));
        }
        i += len;
        if marker == 0xDA {
            // Entropy-coded data up to the next marker that is not a stuffed 0xFF00 or a restart.
            loop {
                match data.get(i..i + 2) {
                    None => {
                        return Some(format!(
                            "the scan data ends at byte {} without an end-of-image marker (FF D9)",
                            data.len()
                        ));
                    }
                    Some([0xFF, b]) if *b != 0x00 && !(0xD0..=0xD7).contains(b) && *b != 0xFF => break,
                    _ => i += 1,
                }
            }
        }
    }
}

/// Where a PNG's chunk list ends early: `None` when it reaches its `IEND` chunk.
fn png_incomplete(data: &[u8]) -> Option<String> {
    let mut i = 8;
    loop {
        let Some(head) = data.get(i..i + 8) else {
            return Some(format!("the data ends at byte {} before the IEND chunk", data.len()));
        };
        let len = u32::from_be_bytes([head[0], head[1], head[2], head[3]]) as usize;
        let end = i.saturating_add(12).saturating_add(len);
        if end > data.len() {
            let name = String::from_utf8_lossy(&head[4..8]).into_owned();
            return Some(format!(
                "chunk {name} at byte {i} needs {} bytes, the file ends at byte {}",
                12 + len,
                data.len()
            ));
        }
        if &head[4..8] == b"IEND" {
            return None;
        }
        i = end;
    }
}

/// Refuses a JPEG or PNG file that ends before its last marker or chunk.
fn check_complete(path: &Path, data: &[u8], format: Option<image::ImageFormat>) -> Result<()> {
    let (kind, problem) = match format {
        Some(image::ImageFormat::Jpeg) => ("JPEG", jpeg_incomplete(data)),
        Some(image::ImageFormat::Png) => ("PNG", png_incomplete(data)),
        _ => return Ok(()),
    };
    match problem {
        None => Ok(()),
        Some(why) => Err(Error::input(path, format!("truncated or corrupt {kind}: {why}"))
            .with_hint("the file was cut short (an interrupted copy or recording): re-record or remove it")),
    }
}

/// Reads an image file as RGB8, applying its EXIF orientation. A truncated JPEG or PNG is an
/// error naming the file.
pub fn read_rgb(path: &Path) -> Result<RgbImage> {
    let bad = |e: image::ImageError| {
        Error::input(path, format!("not a readable image: {e}")).with_hint("pass a JPEG or PNG file")
    };
    let data = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let reader = image::ImageReader::new(Cursor::new(&data[..]));
    let reader = reader.with_guessed_format().map_err(|e| Error::io(path, e))?;
    check_complete(path, &data, reader.format())?;
    let mut decoder = reader.into_decoder().map_err(bad)?;
    let orientation = decoder.orientation().unwrap_or(image::metadata::Orientation::NoTransforms);
    let mut img = image::DynamicImage::from_decoder(decoder).map_err(bad)?;
    img.apply_orientation(orientation);
    Ok(img.into_rgb8()) // no copy when the file is RGB8 already
}

/// Where an annotated copy of `input` goes in `dir`; refuses to overwrite the input itself.
pub fn annotated_path(dir: &Path, input: &Path) -> Result<PathBuf> {
    let name = input.file_name().ok_or_else(|| Error::input(input, "has no file name"))?;
    let out = dir.join(name);
    if let (Ok(a), Ok(b)) = (out.canonicalize(), input.canonicalize())
        && a == b
    {
        return Err(Error::usage(format!(
            "--annotate {} would overwrite the input {}",
            dir.display(),
            input.display()
        ))
        .with_hint("choose another folder for the annotated images"));
    }
    Ok(out)
}

/// Writes `img` to `path` through a temporary file in the same folder and a rename.
pub fn write_atomic(img: &RgbImage, path: &Path) -> Result<()> {
    let dir = path.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let format = image::ImageFormat::from_path(path).unwrap_or(image::ImageFormat::Png);
    let tmp = dir.join(format!(".{}.tmp", path.file_name().and_then(|n| n.to_str()).unwrap_or("image")));
    let fail = |e: String| Error::runtime(format!("writing {}", path.display()), e);
    img.save_with_format(&tmp, format).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        fail(e.to_string())
    })?;
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        fail(e.to_string())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn encoded(format: image::ImageFormat) -> Vec<u8> {
        let img = RgbImage::from_fn(64, 48, |x, y| image::Rgb([(x * 4) as u8, (y * 5) as u8, ((x ^ y) * 3) as u8]));
        let mut out = Cursor::new(Vec::new());
        img.write_to(&mut out, format).unwrap();
        out.into_inner()
    }

    #[test]
    fn complete_files_pass_and_cut_ones_do_not() {
        for (format, kind) in [(image::ImageFormat::Jpeg, "JPEG"), (image::ImageFormat::Png, "PNG")] {
            let data = encoded(format);
            check_complete(Path::new("a"), &data, Some(format)).unwrap();
            // Bytes appended after the end are allowed (some cameras add a trailer).
            let mut trailer = data.clone();
            trailer.extend_from_slice(b"\0\0trailer");
            check_complete(Path::new("a"), &trailer, Some(format)).unwrap();
            for cut in [data.len() - 1, data.len() - 2, data.len() * 6 / 10, 40, 9, 3] {
                let e = check_complete(Path::new("cut.img"), &data[..cut], Some(format)).unwrap_err();
                assert!(e.to_string().starts_with(&format!("cut.img: truncated or corrupt {kind}")), "{cut}: {e}");
                assert!(e.hint().unwrap().contains("re-record or remove it"));
            }
        }
    }
}
