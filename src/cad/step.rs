//! STEP files (ISO 10303-21, AP214) of the parts, for anyone who wants to change them in a CAD
//! program: the same [`Csg`] trees as the meshes, built as exact solids (planes, cylinders,
//! spheres) by Open CASCADE's booleans, driven through its DRAW interpreter (Debian's
//! `occt-draw`), as `--slice` drives prusa-slicer.
//!
//! Why not truck (pure Rust, named in the crate notes): its booleans (truck-shapeops 0.4) give
//! up on the faces these parts share: two touching cuboids (the ears on the body, the upright on
//! the base), a lip cut from a box of the same height. truck-stepio 0.3 also writes an
//! intersection edge's second surface under the first one's entity numbers, so readers misplace
//! every edge a boolean made. Open CASCADE is the kernel FreeCAD and KiCad use, and Debian
//! packages it.
//!
//! The header records the SHA-256 of the STL built from the same kit, so that `cad check` can
//! tell a STEP file that no longer matches its STL without rebuilding it, and carries no time
//! stamp, so the same kit gives the same bytes.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use super::csg::Csg;
use crate::error::{Error, Result};

/// The DRAW interpreter, from Debian's `occt-draw`.
pub const DRAW: &str = "occt-draw";

/// How to get [`DRAW`] and the plugins it loads.
const INSTALL_HINT: &str =
    "install Open CASCADE's DRAW (Debian: apt-get install occt-draw libocct-draw-dev), or build without --step";

/// How the STL's SHA-256 is recorded in the header (FILE_NAME's authorization).
const STL_SHA_PREFIX: &str = "stl sha256 ";

/// What Open CASCADE made of one part.
#[derive(Clone, Debug, serde::Serialize)]
pub struct StepReport {
    pub file: PathBuf,
    /// The exact solid's volume, by Open CASCADE.
    pub volume_mm3: f64,
    pub faces: usize,
}

/// The DRAW script that builds `csg` as one solid named `part`, writes it to `out` as STEP, and
/// prints `PEPPER_KIT_*` lines: validity, the number of solids, faces and the volume.
pub fn draw_script(csg: &Csg, part: &str, out: &Path) -> String {
    let mut script = String::from("pload MODELING DATAEXCHANGE\n");
    let mut next = 0;
    let top = emit(csg, &mut script, &mut next);
    let _ = write!(
        script,
        "unifysamedom result {top}\n\
         set solids [explode result so]\n\
         puts \"PEPPER_KIT_SOLIDS [llength $solids]\"\n\
         if {{[llength $solids] == 1}} {{\n\
         \x20 if {{[string match \"*seems to be valid*\" [checkshape result_1]]}} {{ puts PEPPER_KIT_VALID }}\n\
         \x20 puts \"PEPPER_KIT_FACES [llength [explode result_1 f]]\"\n\
         \x20 puts \"PEPPER_KIT_VOLUME [lindex [vprops result_1] 2]\"\n\
         \x20 param write.step.product.name {part}\n\
         \x20 stepwrite a result_1 {{{}}}\n\
         }}\n\
         exit\n",
        out.display()
    );
    script
}

/// Emits the commands making `csg`; returns the name of the shape made.
fn emit(csg: &Csg, s: &mut String, next: &mut usize) -> String {
    let name = format!("s{next}");
    *next += 1;
    let _ = match csg {
        Csg::Cuboid(b) => {
            let d = b.size();
            writeln!(s, "box {name} {:?} {:?} {:?} {:?} {:?} {:?}", b.min[0], b.min[1], b.min[2], d[0], d[1], d[2])
        }
        Csg::CylZ { x, y, z0, z1, d } => {
            writeln!(s, "pcylinder {name} {:?} {:?}\nttranslate {name} {x:?} {y:?} {z0:?}", d / 2.0, z1 - z0)
        }
        Csg::CylX { y, z, x0, x1, d } => writeln!(
            s,
            "pcylinder {name} {:?} {:?}\ntrotate {name} 0 0 0 0 1 0 90\nttranslate {name} {x0:?} {y:?} {z:?}",
            d / 2.0,
            x1 - x0
        ),
        Csg::PrismY { triangle, y0, y1 } => {
            let pts: Vec<String> =
                triangle.iter().chain([&triangle[0]]).map(|[x, z]| format!("{x:?} {y0:?} {z:?}")).collect();
            writeln!(
                s,
                "polyline {name}w {}\nmkplane {name}f {name}w\nprism {name} {name}f 0 {:?} 0",
                pts.join(" "),
                y1 - y0
            )
        }
        Csg::Sphere { centre: [x, y, z], radius } => {
            writeln!(s, "psphere {name} {radius:?}\nttranslate {name} {x:?} {y:?} {z:?}")
        }
        Csg::Union(parts) => {
            let names: Vec<String> = parts.iter().map(|p| emit(p, s, next)).collect();
            match names.split_first() {
                // An empty union: an empty compound.
                None => writeln!(s, "compound {name}"),
                Some((first, rest)) => {
                    let _ = writeln!(s, "copy {first} {name}");
                    rest.iter().try_for_each(|n| writeln!(s, "bfuse {name} {name} {n}"))
                }
            }
        }
        Csg::Difference(a, b) => {
            let a = emit(a, s, next);
            let b = emit(b, s, next);
            writeln!(s, "bcut {name} {a} {b}")
        }
        Csg::TurnX { solid, degrees, offset: [x, y, z] } => {
            let inner = emit(solid, s, next);
            writeln!(
                s,
                "copy {inner} {name}\ntrotate {name} 0 0 0 1 0 0 {degrees:?}\nttranslate {name} {x:?} {y:?} {z:?}"
            )
        }
    };
    name
}

/// Builds `csg` with Open CASCADE and writes it to `path` as STEP (through a temporary file),
/// recording `stl_sha256` in the header.
pub fn write_step(csg: &Csg, part: &str, path: &Path, stl_sha256: &str) -> Result<StepReport> {
    let dir = super::ScratchDir::new("step")?;
    let raw = dir.path().join(format!("{part}.step"));
    let script_path = dir.path().join(format!("{part}.tcl"));
    std::fs::write(&script_path, draw_script(csg, part, &raw)).map_err(|e| Error::io(&script_path, e))?;
    let output = Command::new(DRAW)
        .arg("-b")
        .arg("-f")
        .arg(&script_path)
        .current_dir(dir.path())
        .output()
        .map_err(|e| Error::runtime(DRAW, format!("cannot run it: {e}")).with_hint(INSTALL_HINT))?;
    let stdout = String::from_utf8_lossy(&output.stdout);
    let value = |key: &str| stdout.lines().find_map(|l| l.strip_prefix(key)).map(str::trim);
    if stdout.contains("Could not open") {
        let missing = stdout.lines().find(|l| l.contains("Could not open")).unwrap_or_default().trim().to_string();
        return Err(Error::runtime(DRAW, format!("cannot load its plugins: {missing}")).with_hint(INSTALL_HINT));
    }
    let solids: usize = value("PEPPER_KIT_SOLIDS ").and_then(|v| v.parse().ok()).unwrap_or(0);
    let fail = |why: String| {
        Error::runtime(format!("{DRAW} ({part})"), format!("Open CASCADE could not build the STEP solid: {why}"))
    };
    if solids != 1 {
        return Err(fail(format!("the booleans gave {solids} solids, not 1")));
    }
    if !stdout.lines().any(|l| l.trim() == "PEPPER_KIT_VALID") {
        return Err(fail("checkshape finds the solid invalid".into()));
    }
    let volume_mm3: f64 = value("PEPPER_KIT_VOLUME ").and_then(|v| v.parse().ok()).unwrap_or(f64::NAN);
    let faces: usize = value("PEPPER_KIT_FACES ").and_then(|v| v.parse().ok()).unwrap_or(0);
    let text = std::fs::read_to_string(&raw).map_err(|e| fail(format!("no STEP file written ({e})")))?;
    let text = with_header(&text, part, stl_sha256).ok_or_else(|| fail("the STEP file has no FILE_NAME".into()))?;
    crate::atomic::write(path, text.as_bytes()).map_err(|(p, e)| Error::io(&p, e))?;
    Ok(StepReport { file: path.to_path_buf(), volume_mm3, faces })
}

/// `step` with its FILE_NAME replaced by one without a time stamp, recording the STL's SHA-256.
fn with_header(step: &str, part: &str, stl_sha256: &str) -> Option<String> {
    let start = step.find("FILE_NAME(")?;
    let end = start + step[start..].find(");")? + 2;
    let file_name = format!(
        "FILE_NAME('{part}.step','',('pepper-kit'),(''),'pepper-kit {}','Open CASCADE','{STL_SHA_PREFIX}{stl_sha256}');",
        env!("CARGO_PKG_VERSION")
    );
    Some(format!("{}{}{}", &step[..start], file_name, &step[end..]))
}

/// The SHA-256 of an STL file's bytes, as the STEP header records it.
pub fn stl_sha256(stl: &[u8]) -> String {
    use sha2::Digest;
    crate::flash::image::hex(&sha2::Sha256::digest(stl))
}

/// The STL SHA-256 recorded in a STEP file's header by [`write_step`].
pub fn recorded_stl_sha256(step: &str) -> Option<&str> {
    let header = &step[..step.find("ENDSEC;")?];
    let start = header.find(STL_SHA_PREFIX)? + STL_SHA_PREFIX.len();
    let hex = &header[start..];
    let end = hex.find(|c: char| !c.is_ascii_hexdigit()).unwrap_or(hex.len());
    (end == 64).then(|| &hex[..end])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cad::layout::Aabb;

    #[test]
    fn the_script_builds_each_primitive_where_the_mesh_has_it() {
        let csg = Csg::union([
            Csg::Cuboid(Aabb::new([1.0, 2.0, 3.0], [4.0, 6.0, 8.0])),
            Csg::cyl_x(5.0, 6.0, -1.0, 2.5, 3.0),
        ])
        .minus(Csg::Sphere { centre: [0.0, 0.0, 9.0], radius: 2.0 })
        .turn_x(90.0, [0.0, 0.0, 1.5]);
        let s = draw_script(&csg, "p", Path::new("/tmp/p.step"));
        assert!(s.contains("box s3 1.0 2.0 3.0 3.0 4.0 5.0\n"), "{s}");
        assert!(s.contains("pcylinder s4 1.5 3.5\ntrotate s4 0 0 0 0 1 0 90\nttranslate s4 -1.0 5.0 6.0\n"), "{s}");
        assert!(s.contains("copy s3 s2\nbfuse s2 s2 s4\n"), "{s}");
        assert!(s.contains("bcut s1 s2 s5\n"), "{s}");
        assert!(s.contains("trotate s0 0 0 0 1 0 0 90.0\nttranslate s0 0.0 0.0 1.5\n"), "{s}");
        assert!(s.contains("unifysamedom result s0\n"), "{s}");
        assert!(s.contains("stepwrite a result_1 {/tmp/p.step}"), "{s}");
    }

    #[test]
    fn the_header_records_the_stl_hash_and_no_time() {
        let raw = "ISO-10303-21;\nHEADER;\nFILE_DESCRIPTION(('x'),'2;1');\nFILE_NAME('a','2026-12-17T01:05:07',('Author'),(\n  'Open CASCADE'),'p','q'\n  ,'Unknown');\nFILE_SCHEMA(('AUTOMOTIVE_DESIGN'));\nENDSEC;\nDATA;\nENDSEC;\n";
        let sha = "ab".repeat(32);
        let text = with_header(raw, "box", &sha).unwrap();
        assert!(!text.contains("2026"), "{text}");
        assert!(text.contains("FILE_SCHEMA"), "{text}");
        assert_eq!(recorded_stl_sha256(&text), Some(sha.as_str()));
        assert_eq!(recorded_stl_sha256(raw), None);
    }
}
