//! `pepper-kit detect`: people and keypoints in images, as a table or JSON lines, optionally
//! with annotated copies of the images. The next images are decoded while the network runs
//! ([`super::sequence`]); the output is in the order of the arguments.

use std::ops::ControlFlow;
use std::path::PathBuf;

use clap::Args;

use super::images::{annotated_path, write_atomic};
use super::sequence::detect_images;
use super::{ModelArgs, Output};
use crate::config::Settings;
use crate::error::{Error, Result};
use crate::perception::annotate::draw_person;
use crate::recording::DetectionRecord;

#[derive(Debug, Args)]
pub struct DetectArgs {
    /// Images to look at (JPEG or PNG).
    #[arg(required = true, value_name = "IMAGE")]
    pub images: Vec<PathBuf>,
    #[command(flatten)]
    pub model: ModelArgs,
    /// Write each image with the skeletons drawn into this folder.
    #[arg(long, value_name = "DIR")]
    pub annotate: Option<PathBuf>,
}

fn table(record: &DetectionRecord) -> String {
    let mut s = format!(
        "{} ({}x{}): {} {}\n",
        record.image.as_deref().unwrap_or("?"),
        record.width,
        record.height,
        record.people.len(),
        if record.people.len() == 1 { "person" } else { "people" }
    );
    if !record.people.is_empty() {
        s.push_str("    #  score   x1      y1      x2      y2      keypoints >= 0.5\n");
    }
    for (i, p) in record.people.iter().enumerate() {
        let seen = p.keypoints.iter().filter(|k| k[2] >= 0.5).count();
        s.push_str(&format!(
            "  {:>3}  {:.3}  {:>6.1}  {:>6.1}  {:>6.1}  {:>6.1}  {seen}/17\n",
            i + 1,
            p.score,
            p.bbox[0],
            p.bbox[1],
            p.bbox[2],
            p.bbox[3]
        ));
    }
    s
}

pub fn run(args: DetectArgs, settings: &mut Settings, out: &Output) -> Result<()> {
    let mut detector = args.model.detector(settings)?;
    let mut failures: Vec<(PathBuf, Error)> = Vec::new();
    // Decoding and preprocessing run a frame or two ahead on a second thread; results in order.
    detect_images(&mut detector, &args.images, |path, detected| {
        let result = detected.and_then(|(img, people)| {
            let record = DetectionRecord {
                frame: None,
                stamp: None,
                image: Some(path.display().to_string()),
                width: img.width(),
                height: img.height(),
                people,
            };
            if let Some(dir) = &args.annotate {
                let target = annotated_path(dir, path)?;
                let mut canvas = img;
                for p in &record.people {
                    draw_person(&mut canvas, p);
                }
                write_atomic(&canvas, &target)?;
            }
            out.record(&record);
            out.text(table(&record));
            Ok(())
        });
        if let Err(e) = result {
            if args.images.len() > 1 {
                out.error(&e);
            }
            failures.push((path.to_path_buf(), e));
        }
        ControlFlow::<()>::Continue(())
    });
    if failures.len() == 1 && args.images.len() == 1 {
        return Err(failures.pop().expect("one failure").1);
    }
    match failures.first() {
        Some((path, first)) => {
            let code_error = Error::input(
                path,
                format!("{} of {} images could not be processed (errors above)", failures.len(), args.images.len()),
            );
            // Keep the first failure's kind: a runtime failure is not an input error.
            if first.exit_code() == 3 {
                return Err(Error::runtime("detect", code_error.to_string()));
            }
            Err(code_error)
        }
        None => Ok(()),
    }
}
