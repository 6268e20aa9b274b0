//! CAD: the generated STL files are current, closed (by our checks and by admesh), slice with
//! prusa-slicer, fit, and the camera pose follows the mount's geometry.

use std::path::Path;
use std::process::Command;

use super::common::*;
use pepper_kit::cad::{self, PartName, TriMesh, fit, slicer};
use pepper_kit::kit::Kit;

/// What `admesh -e -d` says about a file (it exits 0 even on broken meshes).
#[derive(Debug)]
struct Admesh {
    disconnected: u64,
    parts: u64,
    reversed: u64,
    backwards: u64,
    degenerate: u64,
    volume: f64,
}

fn admesh(path: &Path) -> Admesh {
    require_tool("admesh", "admesh");
    let o = Command::new("admesh").args(["-e", "-d"]).arg(path).output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    let field = |label: &str| -> String {
        let line = text
            .lines()
            .find(|l| l.trim_start().starts_with(label))
            .unwrap_or_else(|| panic!("no '{label}' in admesh output:\n{text}"));
        line.split(':').nth(1).unwrap().split_whitespace().last().unwrap().to_string()
    };
    let first = |label: &str| -> String {
        let line = text.lines().find(|l| l.trim_start().starts_with(label)).unwrap();
        line.split(':').nth(1).unwrap().split_whitespace().next().unwrap().to_string()
    };
    let volume =
        text.lines().find(|l| l.contains("Volume")).unwrap().rsplit(':').next().unwrap().trim().parse().unwrap();
    Admesh {
        disconnected: field("Total disconnected facets").parse().unwrap(),
        parts: first("Number of parts").parse().unwrap(),
        reversed: field("Facets reversed").parse().unwrap(),
        backwards: field("Backwards edges").parse().unwrap(),
        degenerate: field("Degenerate facets").parse().unwrap(),
        volume,
    }
}

#[test]
fn the_committed_stl_files_are_what_the_generator_makes() {
    let kit = Kit::builtin();
    let committed = root().join(cad::STL_DIR);
    for part in cad::build_all(&kit) {
        let file = committed.join(part.file_name());
        let bytes = std::fs::read(&file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        assert!(bytes == part.stl, "{} is out of date: run `pepper-kit cad build --slice`", file.display());
    }
    // And the slicer results beside them belong to these files.
    let print = slicer::PrintFile::load(&committed).unwrap();
    for part in cad::build_all(&kit) {
        assert!(
            print.current(part.name.as_str(), &part.stl).is_some(),
            "print.json is stale for {}",
            part.name.as_str()
        );
    }
}

#[test]
fn every_part_is_a_closed_single_shell_for_admesh_too() {
    let dir = tempfile::tempdir().unwrap();
    let o = run(&["cad", "build", "--out", dir.path().to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    for name in PartName::ALL {
        let file = dir.path().join(format!("{}.stl", name.as_str()));
        let ours = TriMesh::read_stl(&file).unwrap().check();
        assert!(ours.ok(), "{}: {:?}", name.as_str(), ours.problems());
        let a = admesh(&file);
        assert_eq!(
            (a.disconnected, a.parts, a.reversed, a.backwards, a.degenerate),
            (0, 1, 0, 0, 0),
            "{}: {a:?}",
            name.as_str()
        );
        assert!(
            (a.volume - ours.volume_mm3).abs() / ours.volume_mm3 < 1e-3,
            "{}: admesh {} vs ours {}",
            name.as_str(),
            a.volume,
            ours.volume_mm3
        );
    }
}

#[test]
fn our_mesh_check_and_admesh_both_see_a_hole() {
    let kit = Kit::builtin();
    let mut mesh = cad::build_all(&kit).remove(0).mesh;
    mesh.triangles.truncate(mesh.triangles.len() - 3);
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("broken.stl");
    std::fs::write(&file, mesh.to_stl()).unwrap();
    assert!(!TriMesh::read_stl(&file).unwrap().check().ok());
    assert!(admesh(&file).disconnected > 0);
}

#[test]
fn every_part_slices_with_prusa_slicer() {
    require_tool("prusa-slicer", "prusa-slicer");
    let kit = Kit::builtin();
    let dir = tempfile::tempdir().unwrap();
    let parts = cad::build_all(&kit);
    let paths = cad::write_parts(&kit, &parts, dir.path()).unwrap();
    for (part, path) in parts.iter().zip(&paths) {
        let r = slicer::slice(&kit, path).unwrap_or_else(|e| panic!("{}: {e}", part.name.as_str()));
        let solid_cm3 = part.mesh.volume() / 1000.0;
        assert!(
            r.filament_cm3 > 0.1 * solid_cm3 && r.filament_cm3 < 1.05 * solid_cm3,
            "{}: {r:?} vs solid {solid_cm3}",
            part.name.as_str()
        );
        assert!((r.filament_g - r.filament_cm3 * kit.printer.filament_density_g_cm3).abs() < 0.05 * r.filament_g);
        assert!(r.print_time_s > 60);
    }
}

#[test]
fn cad_check_passes_on_a_fresh_build_and_fails_on_a_broken_file() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().to_str().unwrap();
    assert!(run(&["cad", "build", "--out", d]).status.success());
    let o = run(&["--json", "cad", "check", d]);
    assert_eq!(o.status.code(), Some(0), "{}{}", stdout(&o), stderr(&o));
    let lines = json_lines(&o);
    let parts: Vec<_> = lines.iter().filter(|l| l.get("part").is_some()).collect();
    assert_eq!(parts.len(), 4);
    for p in &parts {
        let mass = p["solid_mass_g"].as_f64().unwrap();
        let vol = p["volume_mm3"].as_f64().unwrap();
        assert!((mass - vol / 1000.0 * 1.27).abs() < 1e-6);
        assert_eq!(p["ok"], true);
    }
    assert!(lines.iter().filter(|l| l.get("name").is_some()).all(|l| l["ok"] == true));

    let file = dir.path().join("lid_battery.stl");
    let mut mesh = TriMesh::read_stl(&file).unwrap();
    mesh.triangles[0].swap(1, 2);
    std::fs::write(&file, mesh.to_stl()).unwrap();
    let o = run(&["cad", "check", d]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stdout(&o).contains("inconsistent orientation"), "{}", stdout(&o));
}

#[test]
fn fit_checks_fail_when_the_parameters_leave_no_clearance() {
    let kit = Kit::builtin();
    assert!(fit::fit_checks(&kit).iter().all(|c| c.ok), "{:?}", fit::fit_checks(&kit));
    let failing = |sets: &[&str]| -> Vec<String> {
        let k = kit.with_overrides(&sets.iter().map(|s| s.to_string()).collect::<Vec<_>>()).unwrap();
        fit::fit_checks(&k).into_iter().filter(|c| !c.ok).map(|c| c.name).collect()
    };
    // No margin round the board: it touches the walls, and the lid's lip, 1.9 mm in from the
    // walls, dips into the air above the board's edge (the box is only as tall as the board's
    // stack and headroom).
    assert_eq!(failing(&["box.jetson_margin_mm=0.1"]), ["board_fits", "heatsink_headroom"]);
    assert!(failing(&["box.battery_margin_mm=0.0"]).contains(&"battery_fits".to_string()));
    assert_eq!(failing(&["lids.lip_wall_mm=1.0"]), ["walls_at_least_min_wall"]);
    // Larger clearance still builds closed parts that fit, once the tripod screw's counterbore
    // (a design value) is widened for the 11.1 mm head: 11.1 + 2 x 0.6 = 12.3 mm.
    assert_eq!(failing(&["printer.clearance_mm=0.6"]), ["tripod_screw_seats"]);
    let loose = kit
        .with_overrides(&["printer.clearance_mm=0.6".into(), "mount.tripod_counterbore_diameter_mm=12.4".into()])
        .unwrap();
    assert!(fit::fit_checks(&loose).iter().all(|c| c.ok));
    assert!(cad::build_all(&loose).iter().all(|p| p.mesh.check().ok()));
}

/// The fit checks failing on the default kit with `sets` applied.
fn failing_fit_checks(sets: &[&str]) -> Vec<String> {
    let k = Kit::builtin().with_overrides(&sets.iter().map(|s| s.to_string()).collect::<Vec<_>>()).unwrap();
    fit::fit_checks(&k).into_iter().filter(|c| !c.ok).map(|c| c.name).collect()
}

#[test]
fn the_mount_is_checked_against_the_cameras_data_not_its_own_design() {
    // The vendor's data moves while the mount's design stays: the screw no longer passes.
    // The M3 clearance (3.4 mm) leaves a 3.0 mm screw 0.2 mm of play each side (less the
    // polygon's flats): 45.2 mm apart is 0.1 mm per hole and passes, 45.6 mm does not.
    assert!(failing_fit_checks(&["camera.rear_hole_spacing_mm=45.2"]).is_empty());
    assert_eq!(failing_fit_checks(&["camera.rear_hole_spacing_mm=45.6"]), ["camera_holes_line_up"]);
    assert_eq!(failing_fit_checks(&["camera.rear_hole_height_mm=13.0"]), ["camera_holes_line_up"]);
    // 1/4-20 (6.35 mm) in a 6.8 mm hole: 0.225 mm of play.
    assert_eq!(failing_fit_checks(&["camera.tripod_from_front_mm=15.4"]), ["camera_holes_line_up"]);
    // The same change in the design alone is caught the same way.
    assert_eq!(failing_fit_checks(&["mount.camera_screw_spacing_mm=44.4"]), ["camera_holes_line_up"]);
}

#[test]
fn the_screws_of_the_bom_are_checked_against_the_plates_measured_on_the_mesh() {
    // By hand: M3 x 6 through 6 - 3 = 3 mm of upright goes 3 mm into the camera's 3 mm thread;
    // the 1/4 in (6.35 mm) screw through 6 - 3.8 = 2.2 mm of base goes 4.15 mm in.
    let kit = Kit::builtin();
    let checks = fit::fit_checks(&kit);
    let detail = |name: &str| checks.iter().find(|c| c.name == name).unwrap().detail.clone();
    assert!(
        detail("m3_screw_length").contains("through 3.00 mm of plate goes 3.00 mm"),
        "{}",
        detail("m3_screw_length")
    );
    assert!(
        detail("tripod_screw_seats").contains("3.80 mm deep") && detail("tripod_screw_seats").contains("4.15 mm into")
    );
    // A longer M3 from the BOM bottoms out in the camera.
    let text =
        pepper_kit::kit::DEFAULT_KIT_TOML.replace("Screw M3 x 6 (camera to mount)", "Screw M3 x 8 (camera to mount)");
    let long = Kit::parse(&text, std::path::Path::new("k.toml")).unwrap();
    let failed: Vec<_> = fit::fit_checks(&long).into_iter().filter(|c| !c.ok).map(|c| c.name).collect();
    assert_eq!(failed, ["m3_screw_length"]);
    // The old 2.5 mm counterbore leaves the 3.35 mm button head proud: the mount would rock.
    assert_eq!(failing_fit_checks(&["mount.tripod_counterbore_depth_mm=2.5"]), ["tripod_screw_seats"]);
    // A socket-cap head (0.375 in wide, 0.25 in tall) does not sink into this counterbore.
    assert_eq!(failing_fit_checks(&["mount.tripod_screw_head_height_mm=6.35"]), ["tripod_screw_seats"]);
    // A 3/8 in screw goes 7.3 mm into the camera's thread, past the 5 mm it may use.
    assert_eq!(failing_fit_checks(&["mount.tripod_screw_length_mm=9.525"]), ["tripod_screw_seats"]);
}

fn failing_fit_checks_of(change: impl FnOnce(&mut Kit)) -> Vec<String> {
    let mut k = Kit::builtin();
    change(&mut k);
    k.validate().unwrap();
    fit::fit_checks(&k).into_iter().filter(|c| !c.ok).map(|c| c.name).collect()
}

#[test]
fn the_board_mounting_is_checked_against_nvidias_holes_not_the_boxs_standoffs() {
    // The Nano B01's 86 x 58 pattern, centred (what the box used to assume): no standoff
    // under any of the carrier's holes, and the standoffs stand where parts are under the board.
    let b01 = vec![[7.0, 10.5], [93.0, 10.5], [7.0, 68.5], [93.0, 68.5]];
    assert_eq!(
        failing_fit_checks_of(|k| k.jetson.holes_mm = b01.clone()),
        ["standoffs_under_holes", "board_underside_clear"]
    );
    // The design moved alone is caught the same way (the moved standoff also stands in the
    // space kept free under the board); 0.2 mm is within the screw's play.
    assert_eq!(
        failing_fit_checks_of(|k| k.box_.standoffs_mm[3] = [96.0, 74.0]),
        ["standoffs_under_holes", "board_underside_clear"]
    );
    assert!(failing_fit_checks_of(|k| k.box_.standoffs_mm[3] = [96.0, 74.8]).is_empty());
    // Standoffs lower than the parts under the board: the SSD would sit on the floor.
    assert_eq!(failing_fit_checks(&["box.standoff_height_mm=4.0"]), ["board_underside_clear"]);
    assert_eq!(failing_fit_checks(&["jetson.below_board_mm=6.5"]), ["board_underside_clear"]);
}

#[test]
fn every_plug_goes_in_through_the_io_opening_and_a_moved_connector_is_caught() {
    let names = |k: &Kit| k.jetson.connectors.iter().map(|c| c.name.clone()).collect::<Vec<_>>();
    assert!(names(&Kit::builtin()).iter().any(|n| n.contains("DC jack")));
    // A connector on the other long edge: its plug runs into the partition.
    assert_eq!(
        failing_fit_checks_of(|k| k.jetson.connectors[4].edge = pepper_kit::kit::BoardEdge::Far),
        ["plugs_go_in"]
    );
    // A plug taller than the bay: the opening follows it, but its body runs into the floor
    // and the lid.
    assert_eq!(failing_fit_checks_of(|k| k.jetson.connectors[0].plug_mm[1] = 60.0), ["plugs_go_in"]);
    // The box's I/O opening is generated from the plugs: one more plug along the edge gets its room.
    assert!(
        failing_fit_checks_of(|k| {
            let mut c = k.jetson.connectors[5].clone();
            c.along_mm = 35.0;
            k.jetson.connectors.push(c);
        })
        .is_empty()
    );
}

#[test]
fn a_kit_whose_box_outgrows_the_bed_fails_the_cad_check_not_the_kit_loading() {
    // The kit is data (it loads); the box sized from a 250 mm pack does not fit a 220 mm bed.
    assert_eq!(failing_fit_checks(&["battery.size_mm=[250.0, 34.0, 25.0]"]), ["parts_fit_the_bed"]);
}

#[test]
fn the_saddle_is_checked_against_the_heads_data_not_its_own_radius() {
    // The head's crown measured flatter or rounder than the saddle was built for: the pad's
    // gap leaves what the foam takes up (1.1 +- 0.25 mm) at the footprint's edges.
    assert_eq!(failing_fit_checks(&["head.crown_radius_mm=98"]), ["saddle_fits_crown"]);
    assert_eq!(failing_fit_checks(&["head.crown_radius_mm=115"]), ["saddle_fits_crown"]);
    // The same change in the design alone is caught the same way.
    assert_eq!(failing_fit_checks(&["mount.saddle_radius_mm=115"]), ["saddle_fits_crown"]);
    // A thinner pad than the saddle leaves room for: still within the foam's take-up.
    assert!(failing_fit_checks(&["mount.pad_thickness_mm=1.0"]).is_empty());
}

#[test]
fn the_nominal_in_head_follows_the_crown_the_saddle_and_the_tilt() {
    // A second derivation from the kit's raw numbers: camera_link sits, in the mount, at the
    // tripod hole plus Intel's offset and on the shelf; the mount turns by tilt_deg about the
    // base's middle, which rests saddle + pad over the crown's top.
    let kit = Kit::builtin();
    for tilt in [0.0f64, 8.0, 20.0] {
        let k = kit.with_overrides(&[format!("mount.tilt_deg={tilt}")]).unwrap();
        let (m, c) = (&k.mount, &k.camera);
        let length = m.tab_length_mm + m.upright_thickness_mm + c.size_mm[0];
        let mid = length / 2.0 - (m.tab_length_mm + m.upright_thickness_mm);
        let dx = c.size_mm[0] - m.tripod_hole_from_front_mm + c.camera_link_from_tripod_mm[0] - mid;
        let dz = m.base_thickness_mm + c.camera_link_from_tripod_mm[2];
        let (s, co) = tilt.to_radians().sin_cos();
        let want = [
            k.head.crown_top_m[0] * 1000.0 + dx * co + dz * s,
            c.camera_link_from_tripod_mm[1],
            k.head.crown_top_m[1] * 1000.0 + m.saddle_min_thickness_mm + m.pad_thickness_mm - dx * s + dz * co,
        ];
        let got = cad::camera_in_head(&k);
        let t = got.translation.vector * 1000.0;
        for i in 0..3 {
            assert!((t[i] - want[i]).abs() < 1e-9, "tilt {tilt}: axis {i}: {} vs {}", t[i], want[i]);
        }
        // The camera looks down by the tilt: its x axis drops by sin(tilt).
        let forward = got.rotation * nalgebra::Vector3::x();
        assert!((forward.z + s).abs() < 1e-12, "tilt {tilt}: forward {forward}");
    }
    let o = json_lines(&run(&["--json", "cad", "pose", "--frame", "Head"]));
    assert_eq!(o.len(), 3);
    assert_eq!(o[0]["parent"], "Head");
    assert_eq!(o[1]["child"], "camera_color_optical_frame");
    // The colour optical frame is 15 mm left of camera_link and looks along camera_link's x.
    let y = |i: usize| o[i]["translation_m"][1].as_f64().unwrap();
    assert!((y(1) - y(0) - 0.015).abs() < 1e-9);
    assert!((o[0]["rpy_deg"][1].as_f64().unwrap() - kit.mount.tilt_deg).abs() < 1e-9);
}

#[test]
fn the_camera_pose_sits_in_the_camera_and_follows_the_mount() {
    let kit = Kit::builtin();
    let pose = cad::camera_pose(&kit);
    let l = pepper_kit::cad::layout::MountLayout::new(&kit);
    let t = pose.translation_m.map(|v| v * 1000.0);
    for i in 0..3 {
        assert!(
            t[i] > l.camera.min[i] && t[i] < l.camera.max[i],
            "camera_link {t:?} outside the camera body {:?}",
            l.camera
        );
    }
    let mount = TriMesh::from_manifold(&pepper_kit::cad::parts::camera_mount_solid(&kit));
    assert!(!mount.contains(t));
    // The camera rests on the mount's top: a thicker base lifts camera_link by as much.
    let thick = kit.with_overrides(&["mount.base_thickness_mm=8.0".into()]).unwrap();
    let dz = cad::camera_pose(&thick).translation_m[2] - pose.translation_m[2];
    assert!((dz - 0.002).abs() < 1e-9);
    let o = json_lines(&run(&["--json", "cad", "pose"]));
    assert_eq!(o[0]["parent"], "mount");
    assert_eq!(o[0]["translation_m"][2].as_f64().unwrap(), pose.translation_m[2]);
}

#[test]
fn the_preview_pictures_in_the_docs_are_what_the_renderer_makes() {
    let kit = Kit::builtin();
    for part in cad::build_all(&kit) {
        let path = root().join(cad::PREVIEW_DIR).join(format!("{}.png", part.name.as_str()));
        let committed = image::open(&path)
            .unwrap_or_else(|e| panic!("{}: {e} (run `pepper-kit cad preview`)", path.display()))
            .to_rgb8();
        let fresh = cad::preview::render(&part.mesh, committed.width(), committed.height());
        assert!(committed == fresh, "{} is out of date: run `pepper-kit cad preview`", path.display());
        // The part fills a good share of the picture, not a speck or a blank.
        let filled = fresh.pixels().filter(|p| **p != cad::preview::BACKGROUND).count();
        let share = filled as f64 / (fresh.width() * fresh.height()) as f64;
        assert!((0.1..0.9).contains(&share), "{}: {share:.2}", part.name.as_str());
    }
    for view in cad::assembly::View::ALL {
        let path = root().join(cad::PREVIEW_DIR).join(format!("{}.png", view.as_str()));
        let committed = image::open(&path)
            .unwrap_or_else(|e| panic!("{}: {e} (run `pepper-kit cad preview`)", path.display()))
            .to_rgb8();
        let fresh = cad::assembly::render(&kit, view, committed.width(), committed.height());
        assert!(committed == fresh, "{} is out of date: run `pepper-kit cad preview`", path.display());
    }
}

/// The fit checks failing on the default kit with one text replaced in its TOML (a bought
/// part's name in the BOM, which carries its size).
fn failing_fit_checks_with_text(from: &str, to: &str) -> Vec<String> {
    assert!(pepper_kit::kit::DEFAULT_KIT_TOML.contains(from), "{from}");
    let text = pepper_kit::kit::DEFAULT_KIT_TOML.replace(from, to);
    let k = Kit::parse(&text, std::path::Path::new("k.toml")).unwrap();
    fit::fit_checks(&k).into_iter().filter(|c| !c.ok).map(|c| c.name).collect()
}

#[test]
fn the_lids_are_screwed_down_with_the_boms_screws_and_inserts() {
    // By hand: an M3 x 8 through the 3 mm plate leaves a 5 mm tip, in a 5.7 mm insert pressed
    // into a 7.5 mm bore; four screws per lid.
    let checks = fit::fit_checks(&Kit::builtin());
    let d = &checks.iter().find(|c| c.name == "lids_screw_down").unwrap().detail;
    assert!(d.contains("8 M3 x 8 screws") && d.contains("at least 5.0 mm of a 5.7 mm insert"), "{d}");
    // Too short: an M3 x 4 engages 1 mm. Too long: an M3 x 12's 9 mm tip bottoms out.
    assert_eq!(failing_fit_checks_with_text("Screw M3 x 8 (lids", "Screw M3 x 4 (lids"), ["lids_screw_down"]);
    assert_eq!(failing_fit_checks_with_text("Screw M3 x 8 (lids", "Screw M3 x 12 (lids"), ["lids_screw_down"]);
    // An insert longer than its bore.
    assert_eq!(
        failing_fit_checks_with_text("insert M3 x 5.7, brass (in the lid", "insert M3 x 8.1, brass (in the lid"),
        ["lids_screw_down"]
    );
    // A 7 mm plate leaves the M3 x 8 one millimetre of thread; a 2.8 mm hole lets no M3 through.
    assert_eq!(failing_fit_checks(&["lids.thickness_mm=7.0"]), ["lids_screw_down"]);
    assert_eq!(failing_fit_checks(&["lids.screw_clearance_mm=2.8"]), ["lids_screw_down"]);
    // A bore too shallow for the insert.
    assert_eq!(failing_fit_checks(&["box.lid_insert_depth_mm=5.0"]), ["lids_screw_down"]);
    // The lids still close over the bosses with the clearance either way (their lips are
    // notched round them), and each lid's holes stand over its own bay's bosses.
    assert!(failing_fit_checks(&["box.lid_boss_diameter_mm=10.0"]).is_empty());
}

#[test]
fn the_switch_clips_into_the_end_wall_with_room_behind_it() {
    let checks = fit::fit_checks(&Kit::builtin());
    let d = &checks.iter().find(|c| c.name == "switch_fits").unwrap().detail;
    // Measured on the mesh: the box's 2.4 mm wall, within the clips' 1-3 mm.
    assert!(d.contains("cut-out open, in 2.4") && d.contains("mm of wall") && d.contains("bezel on flat wall"), "{d}");
    // The switch maker's data moves, the box does not follow: each is caught.
    // A 40 mm body runs into the battery (the wiring strip is 24 mm).
    let f = fit::fit_checks(&Kit::builtin().with_overrides(&["power.switch_depth_mm=40.0".into()]).unwrap());
    let s = f.iter().find(|c| c.name == "switch_fits").unwrap();
    assert!(!s.ok && s.detail.contains("the battery"), "{}", s.detail);
    // Clips for 1-2 mm panels do not hold on the 2.4 mm wall.
    assert_eq!(failing_fit_checks(&["power.switch_panel_mm=[1.0, 2.0]"]), ["switch_fits"]);
    // A bezel taller than the wall has no flat wall to lie on.
    assert_eq!(failing_fit_checks(&["power.switch_bezel_mm=[21.0, 42.0]"]), ["switch_fits"]);
    // A cut-out wider than the room by the battery reaches into the outer wall.
    assert_eq!(
        failing_fit_checks(&["power.switch_cutout_mm=[44.0, 12.9]", "power.switch_bezel_mm=[46.0, 15.0]"]),
        ["switch_fits"]
    );
}

#[test]
fn the_3mf_files_carry_the_print_settings_and_prusa_slicer_reads_them() {
    require_tool("prusa-slicer", "prusa-slicer");
    let kit = Kit::builtin();
    let committed = root().join(cad::STL_DIR);
    for part in cad::build_all(&kit) {
        let file = committed.join(part.file_name_3mf());
        let bytes = std::fs::read(&file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        let now = cad::threemf::to_3mf(&kit, part.name.as_str(), &part.mesh).unwrap();
        assert!(bytes == now, "{} is out of date: run `pepper-kit cad build --slice`", file.display());
    }
    // PrusaSlicer opens the file with no settings given and slices it with the kit's, not its
    // own defaults (0.3 mm layers, 3 perimeters, 20 % infill, no brim): its G-code ends with
    // the configuration it used.
    let dir = tempfile::tempdir().unwrap();
    let gcode = dir.path().join("lid.gcode");
    let o = Command::new("prusa-slicer")
        .arg("--export-gcode")
        .arg("--output")
        .arg(&gcode)
        .arg(committed.join("lid_battery.3mf"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&gcode).unwrap();
    for line in [
        "; layer_height = 0.2",
        "; perimeters = 4",
        "; fill_density = 30%",
        "; brim_width = 5",
        "; filament_type = PETG",
    ] {
        assert!(text.lines().any(|l| l == line), "{line} not in the G-code's configuration");
    }
    // The same part as the STL sliced with the settings given on the command line.
    let from_3mf = slicer::parse_gcode_summary(&text, "").unwrap();
    let from_stl = slicer::PrintFile::load(&committed).unwrap().parts["lid_battery"].clone();
    assert!(
        (from_3mf.filament_g - from_stl.filament_g).abs() < 0.02 * from_stl.filament_g,
        "3MF {from_3mf:?} vs STL {from_stl:?}"
    );
}

#[test]
fn the_cameras_usb_c_plug_goes_in_on_the_mount_on_the_head() {
    let checks = fit::fit_checks(&Kit::builtin());
    let c = checks.iter().find(|c| c.name == "camera_plug_fits").unwrap();
    assert!(c.ok && c.detail.contains("10.35 mm behind its front"), "{}", c.detail);
    // A mount as wide as the camera (100 mm against its 90): the upright stands where the
    // right-angle plug's body runs back; the straight plug still goes in.
    let f = fit::fit_checks(&Kit::builtin().with_overrides(&["mount.width_mm=100.0".into()]).unwrap());
    let c = f.iter().find(|c| c.name == "camera_plug_fits").unwrap();
    assert!(!c.ok && c.detail.contains("right-angle") && !c.detail.contains("straight"), "{}", c.detail);
}

/// What Open CASCADE's STEP reader makes of a file, as a CAD program would open it.
#[derive(Debug)]
struct StepRead {
    valid: bool,
    solids: usize,
    volume: f64,
    /// xmin, ymin, zmin, xmax, ymax, zmax.
    bbox: [f64; 6],
}

fn occt_read(step: &Path) -> StepRead {
    require_tool("occt-draw", "occt-draw libocct-draw-dev");
    let dir = tempfile::tempdir().unwrap();
    let script = dir.path().join("read.tcl");
    std::fs::write(
        &script,
        format!(
            "pload MODELING DATAEXCHANGE\nstepread {{{}}} a *\n\
             if {{[string match \"*seems to be valid*\" [checkshape a_1]]}} {{ puts READ_VALID }}\n\
             puts [nbshapes a_1]\n\
             puts \"READ_VOLUME [lindex [vprops a_1] 2]\"\n\
             puts \"READ_BBOX [bounding a_1 -optimal]\"\nexit\n",
            step.display()
        ),
    )
    .unwrap();
    let o = Command::new("occt-draw").arg("-b").arg("-f").arg(&script).output().unwrap();
    let text = stdout(&o);
    let value = |key: &str| {
        text.lines().find_map(|l| l.strip_prefix(key)).unwrap_or_else(|| panic!("no {key} in:\n{text}")).trim()
    };
    let bbox: Vec<f64> = value("READ_BBOX ").split_whitespace().map(|v| v.parse().unwrap()).collect();
    StepRead {
        valid: text.lines().any(|l| l.trim() == "READ_VALID"),
        solids: text
            .lines()
            .find_map(|l| l.trim().strip_prefix("SOLID").and_then(|r| r.trim().strip_prefix(':')))
            .unwrap_or_else(|| panic!("no solid count in:\n{text}"))
            .trim()
            .parse()
            .unwrap(),
        volume: value("READ_VOLUME ").parse().unwrap(),
        bbox: bbox.try_into().unwrap(),
    }
}

#[test]
fn the_committed_step_files_are_exact_solids_of_the_stl_files() {
    let kit = Kit::builtin();
    let committed = root().join(cad::STL_DIR);
    for part in cad::build_all(&kit) {
        let step = committed.join(part.file_name_step());
        let text = std::fs::read_to_string(&step).unwrap_or_else(|e| panic!("{}: {e}", step.display()));
        assert_eq!(
            cad::step::recorded_stl_sha256(&text),
            Some(cad::step::stl_sha256(&part.stl).as_str()),
            "{} is out of date: run `pepper-kit cad build --slice --step`",
            step.display()
        );
        // Open CASCADE reads one valid solid with the STL's volume (admesh's, on the 48-facet
        // circles and the 160-segment sphere: within 0.3 %) and its bounding box.
        let read = occt_read(&step);
        let stl = admesh(&committed.join(part.file_name()));
        assert!(read.valid && read.solids == 1, "{}: {read:?}", step.display());
        let rel = (read.volume - stl.volume).abs() / stl.volume;
        assert!(rel < 0.003, "{}: STEP {} mm^3, STL {} mm^3", step.display(), read.volume, stl.volume);
        let (lo, hi) = part.mesh.bbox();
        for i in 0..3 {
            assert!(
                (read.bbox[i] - lo[i]).abs() < 0.05 && (read.bbox[i + 3] - hi[i]).abs() < 0.05,
                "{read:?} vs {lo:?} {hi:?}"
            );
        }
        // Exact circles and spheres, not facets: a cylindrical face for each standoff and boss
        // and each of their bores, the crown's sphere under the mount.
        let count = |entity: &str| text.matches(entity).count();
        match part.name {
            PartName::Box => {
                let l = cad::layout::BoxLayout::new(&kit);
                let round = l.standoffs.len() + l.lid_jetson.screws.len() + l.lid_battery.screws.len();
                assert!(count("CYLINDRICAL_SURFACE(") >= 2 * round, "{} cylinders", count("CYLINDRICAL_SURFACE("));
            }
            PartName::CameraMount => assert_eq!(count("SPHERICAL_SURFACE("), 1),
            PartName::LidJetson | PartName::LidBattery => assert!(count("CYLINDRICAL_SURFACE(") >= 4),
        }
        assert_eq!(count("FACETED_BREP"), 0);
    }
}

#[test]
fn cad_check_names_a_step_file_built_from_another_kit() {
    let (dir, other) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let (d, o) = (dir.path().to_str().unwrap(), other.path().to_str().unwrap());
    let built = run(&["--json", "cad", "build", "--step", "--out", d]);
    assert!(built.status.success(), "{}", stderr(&built));
    let lid_volume = |lines: &[serde_json::Value]| {
        lines.iter().find(|l| l["part"] == "lid_jetson").unwrap()["step"]["volume_mm3"].as_f64().unwrap()
    };
    let before = lid_volume(&json_lines(&built));
    assert_eq!(code(&run(&["cad", "check", d])), 0);
    // Wider screw holes in the lids: a different solid, and a stale STEP file once copied in.
    let changed = run(&["--json", "cad", "build", "--step", "--out", o, "--set", "lids.screw_clearance_mm=4.0"]);
    assert!(changed.status.success(), "{}", stderr(&changed));
    let after = lid_volume(&json_lines(&changed));
    assert!(
        before - after > 4.0 * 3.0 * std::f64::consts::PI / 4.0 * (4.0f64.powi(2) - 3.4f64.powi(2)) * 0.9,
        "{before} -> {after}"
    );
    std::fs::copy(other.path().join("lid_jetson.step"), dir.path().join("lid_jetson.step")).unwrap();
    let checked = run(&["cad", "check", d]);
    assert_eq!(code(&checked), 1, "{}", stdout(&checked));
    assert!(stdout(&checked).contains("lid_jetson.step was not built from this STL"), "{}", stdout(&checked));
}

#[test]
fn cad_build_step_without_open_cascade_says_what_to_install_and_writes_no_step_file() {
    let dir = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_pepper-kit"))
        .args(["cad", "build", "--step", "--out"])
        .arg(dir.path())
        .current_dir(root())
        .env("PATH", dir.path())
        .output()
        .unwrap();
    assert_eq!(code(&o), 3, "{}", stderr(&o));
    assert!(stderr(&o).contains("occt-draw") && stderr(&o).contains("apt-get install occt-draw"), "{}", stderr(&o));
    let steps = std::fs::read_dir(dir.path())
        .unwrap()
        .filter(|e| e.as_ref().unwrap().path().extension() == Some("step".as_ref()));
    assert_eq!(steps.count(), 0);
}

#[test]
fn the_battery_is_held_down_by_the_foam_pad_for_every_pack_height() {
    // By hand, on the meshes: 37.0 mm from the floor to the lid, so 12 mm over the 25 mm pack;
    // the 15 mm pad is squeezed (15 - (37 - 24)) / 15 = 13 % by a 24 mm pack and
    // (15 - (37 - 27)) / 15 = 33 % by a 27 mm one, within 10-50 %.
    let kit = Kit::builtin();
    let held = fit::fit_checks(&kit).into_iter().find(|c| c.name == "battery_held_down").unwrap();
    assert!(
        held.ok && held.detail.contains("37.0 mm") && held.detail.contains("13 %") && held.detail.contains("33 %"),
        "{}",
        held.detail
    );
    // A thinner pad leaves the thinnest packs loose; a pack thicker than the range crushes it.
    assert_eq!(failing_fit_checks(&["lids.battery_pad_mm=10.0"]), ["battery_held_down"]);
    assert_eq!(failing_fit_checks(&["battery.height_range_mm=[24.0, 30.0]"]), ["battery_held_down"]);
    // So is the box changing round the same pad: taller standoffs on the Jetson's side raise
    // the lid out of the pad's reach.
    assert_eq!(failing_fit_checks(&["box.standoff_height_mm=9.0"]), ["battery_held_down"]);
}
