//! Parametric printable parts: the camera mount, the box (Jetson and battery compartments,
//! partition, vents, cable cut-outs, strap ears) and the two lids, generated from the kit
//! description with manifold-rs (watertight booleans) and written as binary STL in mm.
//!
//! - [`layout`]: where everything goes, as numbers (and the camera's nominal pose);
//! - [`parts`]: the solids, as [`csg`] trees of primitives and booleans;
//! - [`step`]: the same trees as exact solids in STEP files (Open CASCADE);
//! - [`mesh`]: meshes, STL, and the closed-2-manifold checks;
//! - [`fit`]: fit checks on the solids;
//! - [`slicer`]: PrusaSlicer's filament use and print time, and the print settings;
//! - [`threemf`]: 3MF files with the print settings;
//! - [`preview`]: preview pictures for the docs;
//! - [`assembly`]: the kit put together (the bought parts in the box, an exploded view).

pub mod assembly;
pub mod csg;
pub mod fit;
pub mod layout;
pub mod mesh;
pub mod parts;
pub mod preview;
pub mod slicer;
pub mod step;
pub mod threemf;

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::error::{Error, Result};
use crate::kit::Kit;
pub use layout::{CameraPose, camera_in_head, camera_pose, mount_in_head_mm};
pub use mesh::{MeshReport, TriMesh};
pub use parts::PartName;

/// Where the generated STL files are kept in the repository.
pub const STL_DIR: &str = "cad/stl";

/// Where the parts' preview pictures for the docs are kept.
pub const PREVIEW_DIR: &str = "docs/img";

/// A scratch folder under the system's temporary folder, removed with everything in it when
/// dropped (for the slicer's G-code and Open CASCADE's script and STEP file).
pub(crate) struct ScratchDir(PathBuf);

impl ScratchDir {
    pub(crate) fn new(what: &str) -> Result<ScratchDir> {
        use std::sync::atomic::{AtomicU64, Ordering};
        static N: AtomicU64 = AtomicU64::new(0);
        let n = N.fetch_add(1, Ordering::Relaxed);
        let dir = std::env::temp_dir().join(format!("pepper-kit-{what}-{}-{n}", std::process::id()));
        std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
        Ok(ScratchDir(dir))
    }

    pub(crate) fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for ScratchDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// One generated part.
#[derive(Clone, Debug)]
pub struct BuiltPart {
    pub name: PartName,
    /// In print orientation.
    pub mesh: TriMesh,
    /// Binary STL of `mesh`.
    pub stl: Vec<u8>,
}

impl BuiltPart {
    pub fn file_name(&self) -> String {
        format!("{}.stl", self.name.as_str())
    }

    pub fn file_name_3mf(&self) -> String {
        format!("{}.3mf", self.name.as_str())
    }

    pub fn file_name_step(&self) -> String {
        format!("{}.step", self.name.as_str())
    }
}

/// Builds every part in its print orientation.
pub fn build_all(kit: &Kit) -> Vec<BuiltPart> {
    PartName::ALL
        .into_iter()
        .map(|name| {
            let mesh = TriMesh::from_manifold(&parts::print_solid(kit, name));
            let stl = mesh.to_stl();
            BuiltPart { name, mesh, stl }
        })
        .collect()
}

/// Writes each part's STL and 3MF (with the kit's print settings) into `dir` (created when
/// missing), each through a temporary file so that an interrupted build leaves no half-written
/// part; returns the STL paths.
pub fn write_parts(kit: &Kit, parts: &[BuiltPart], dir: &Path) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let write = |path: PathBuf, bytes: &[u8]| crate::atomic::write(&path, bytes).map_err(|(p, e)| Error::io(&p, e));
    parts
        .iter()
        .map(|p| {
            let path = dir.join(p.file_name());
            write(path.clone(), &p.stl)?;
            write(dir.join(p.file_name_3mf()), &threemf::to_3mf(kit, p.name.as_str(), &p.mesh)?)?;
            Ok(path)
        })
        .collect()
}

/// The mesh check of one STL file, with its mass at the filament's density.
#[derive(Clone, Debug, Serialize)]
pub struct PartReport {
    pub part: String,
    pub file: PathBuf,
    pub volume_mm3: f64,
    pub bbox_mm: [f64; 3],
    /// Mass of the solid part (100 % infill) at the filament density.
    pub solid_mass_g: f64,
    /// Whether the file is what the kit generates now.
    pub up_to_date: bool,
    /// The part's STEP file next to it, when there is one: whether it was built from the same
    /// STL (by the SHA-256 its header records).
    pub step_up_to_date: Option<bool>,
    pub mesh: MeshReport,
    pub ok: bool,
    pub problems: Vec<String>,
}

/// Checks the STL files of `dir` against the mesh rules and the kit's current parts.
pub fn check_dir(kit: &Kit, dir: &Path) -> Result<Vec<PartReport>> {
    let built = build_all(kit);
    let mut out = Vec::new();
    for part in &built {
        let file = dir.join(part.file_name());
        if !file.is_file() {
            return Err(Error::input(&file, "missing").with_hint("run `pepper-kit cad build --out DIR` first"));
        }
        let mesh = TriMesh::read_stl(&file)?;
        let report = mesh.check();
        let bytes = std::fs::read(&file).map_err(|e| Error::io(&file, e))?;
        let up_to_date = bytes == part.stl;
        let mut problems = report.problems();
        if !up_to_date {
            problems.push("differs from what the kit generates now (run `cad build`)".to_string());
        }
        let step_file = dir.join(part.file_name_step());
        let step_up_to_date = match std::fs::read_to_string(&step_file) {
            Ok(text) => Some(step::recorded_stl_sha256(&text) == Some(step::stl_sha256(&part.stl).as_str())),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
            Err(e) => return Err(Error::io(&step_file, e)),
        };
        if step_up_to_date == Some(false) {
            problems.push(format!("{} was not built from this STL (run `cad build --step`)", step_file.display()));
        }
        let bbox_mm = [0, 1, 2].map(|i| report.bbox_max[i] - report.bbox_min[i]);
        out.push(PartReport {
            part: part.name.as_str().to_string(),
            file,
            volume_mm3: report.volume_mm3,
            bbox_mm,
            solid_mass_g: report.volume_mm3 / 1000.0 * kit.printer.filament_density_g_cm3,
            up_to_date,
            step_up_to_date,
            ok: problems.is_empty(),
            problems,
            mesh: report,
        });
    }
    Ok(out)
}
