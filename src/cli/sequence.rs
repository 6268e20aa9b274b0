//! Image sequences as `detect` and `perceive` run them: each image is decoded and
//! preprocessed on a second thread while the network runs on the one before
//! ([`run_ahead`], at most [`AHEAD`] frames ahead, never reordered), so decoding a JPEG or a
//! PNG costs no frame time as long as it is quicker than the network. The tensors go back to
//! the worker to be filled again: no allocation per frame once the sequence is going.
//!
//! A file that does not read gives its error in its place in the sequence, naming the file,
//! exactly as a one-thread loop would.

use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::sync::mpsc;

use image::RgbImage;

use super::images::read_rgb;
use crate::error::Result;
use crate::perception::Person2D;
use crate::perception::ahead::run_ahead;
use crate::perception::model::{Detector, Prepared, Preprocessor};

/// How many frames the worker may have ready beyond the one the network is on.
pub const AHEAD: usize = 2;

/// Tensors on their way back from the network to the worker that fills them.
pub struct Spares {
    back: mpsc::Sender<Prepared>,
    spare: mpsc::Receiver<Prepared>,
}

impl Default for Spares {
    fn default() -> Self {
        let (back, spare) = mpsc::channel();
        Spares { back, spare }
    }
}

impl Spares {
    /// The two ends: the worker takes from the receiver, the network gives back to the sender.
    pub fn split(self) -> (mpsc::Sender<Prepared>, mpsc::Receiver<Prepared>) {
        (self.back, self.spare)
    }
}

/// Decodes `image` into a spare tensor (or a new one while there is none yet).
pub fn prepare(pre: &mut Preprocessor, spare: &mpsc::Receiver<Prepared>, image: &RgbImage) -> Prepared {
    let mut prepared = spare.try_recv().unwrap_or_default();
    pre.prepare_into(image, &mut prepared);
    prepared
}

/// Detects people in each image, in order; `each` gets the path and the image with its people,
/// or the error of that image (unreadable, or the network failed), and may stop the sequence.
pub fn detect_images<B>(
    detector: &mut Detector,
    paths: &[PathBuf],
    mut each: impl FnMut(&Path, Result<(RgbImage, Vec<Person2D>)>) -> ControlFlow<B>,
) -> Option<B> {
    detect_images_ahead(detector, paths, AHEAD, |_, path, detected| each(path, detected))
}

/// [`detect_images`] with the worker `ahead` frames ahead; 0 does everything on this thread,
/// one frame after the other (the benchmark's baseline). `each` also gets the detector, free
/// between two frames (the benchmark times the bare network there).
pub fn detect_images_ahead<B>(
    detector: &mut Detector,
    paths: &[PathBuf],
    ahead: usize,
    mut each: impl FnMut(&mut Detector, &Path, Result<(RgbImage, Vec<Person2D>)>) -> ControlFlow<B>,
) -> Option<B> {
    let mut pre = detector.preprocessor();
    let (back, spare) = Spares::default().split();
    run_ahead(
        paths.iter(),
        ahead,
        move |path| {
            let loaded = read_rgb(path).map(|image| {
                let prepared = prepare(&mut pre, &spare, &image);
                (image, prepared)
            });
            (path, loaded)
        },
        |(path, loaded)| {
            let result = loaded.and_then(|(image, prepared)| {
                let people = detector.detect_prepared(&prepared);
                let _ = back.send(prepared); // the worker may have finished: then it is dropped
                Ok((image, people?))
            });
            each(detector, path, result)
        },
    )
}
