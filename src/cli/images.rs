//! Reading images the way OpenCV's `imread` does (EXIF orientation applied) and writing
//! annotated images without ever leaving a half-written file.

use std::path::{Path, PathBuf};

use image::{ImageDecoder, RgbImage};

use crate::error::{Error, Result};

/// Reads an image file as RGB8, applying its EXIF orientation.
pub fn read_rgb(path: &Path) -> Result<RgbImage> {
    let bad = |e: image::ImageError| {
        Error::input(path, format!("not a readable image: {e}")).with_hint("pass a JPEG or PNG file")
    };
    let reader = image::ImageReader::open(path).map_err(|e| Error::io(path, e))?;
    let reader = reader.with_guessed_format().map_err(|e| Error::io(path, e))?;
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
