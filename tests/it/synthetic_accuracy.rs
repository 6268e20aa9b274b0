//! The perception stages on the simulated scenes, scored on every frame where a person is in
//! view: coverage, torso yaw (and in profile), gaze, whether the yaws' sigmas are not overconfident,
//! field of view, ID switches, position.
//! The settings were tuned on seeds 7 and 8; the bounds are asserted on held-out seeds 101 and
//! 102. Writes the table to `target/tmp/synthetic-accuracy.md` (copied into docs/accuracy.md).

use pepper_kit::perception::pipeline::PerceiveParams;

use crate::synthetic::SensorNoise;
use crate::synthetic::eval::{HEADER, Scores, row, run_scene};
use crate::synthetic::scenes::SCENES;

/// Seeds the settings were tuned on, and held-out seeds the bounds are asserted on (the
/// table's), and two more held-out pairs the same bounds over all scenes must hold on.
pub const TUNING_SEEDS: [u64; 2] = [7, 8];
pub const HELD_OUT_SEEDS: [u64; 2] = [101, 102];
pub const MORE_HELD_OUT_SEEDS: [[u64; 2]; 2] = [[103, 104], [105, 106]];

/// Every scene's scores over `seeds` (each scene merged over the seeds).
fn scores_over(seeds: &[u64]) -> Vec<Scores> {
    SCENES
        .iter()
        .map(|scene| {
            let mut merged = Scores::default();
            for &seed in seeds {
                merged.merge(&run_scene(scene, SensorNoise::default(), seed, &PerceiveParams::default()));
            }
            merged
        })
        .collect()
}

fn held_out() -> &'static [Scores] {
    static SCORES: std::sync::OnceLock<Vec<Scores>> = std::sync::OnceLock::new();
    SCORES.get_or_init(|| scores_over(&HELD_OUT_SEEDS))
}

fn table(scores: &[Scores]) -> (String, Scores) {
    let mut all = Scores::default();
    let mut table = format!("{HEADER}\n");
    for (scene, s) in SCENES.iter().zip(scores) {
        table.push_str(&row(scene.name, s));
        table.push('\n');
        all.merge(s);
    }
    table.push_str(&row("**all scenes**", &all));
    table.push('\n');
    (table, all)
}

#[test]
fn accuracy_on_held_out_seeds_meets_the_bar() {
    let (table, all) = table(held_out());
    let out = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("synthetic-accuracy.md");
    std::fs::write(&out, &table).unwrap();
    println!("{table}");
    assert_meets_the_bar(held_out(), &all, &HELD_OUT_SEEDS);
}

/// The bar over all scenes, and per scene and run at most one ID switch, coverage of
/// at least 85 % and a field-of-view accuracy of 97 % clear of the field of view's edge.
fn assert_meets_the_bar(scenes: &[Scores], all: &Scores, seeds: &[u64]) {
    assert!(all.coverage() >= 0.95, "seeds {seeds:?}: coverage {:.3}", all.coverage());
    assert!(all.torso.median() <= 4.0, "seeds {seeds:?}: torso median {}", all.torso.median());
    assert!(all.torso.p90() <= 15.0, "seeds {seeds:?}: torso p90 {}", all.torso.p90());
    assert!(all.torso_profile.median() <= 12.0, "seeds {seeds:?}: profile median {}", all.torso_profile.median());
    assert!(all.gaze.median() <= 10.0, "seeds {seeds:?}: gaze median {}", all.gaze.median());
    assert!(all.gaze.p90() <= 30.0, "seeds {seeds:?}: gaze p90 {}", all.gaze.p90());
    assert!(all.fov_accuracy() >= 0.97, "seeds {seeds:?}: field-of-view accuracy {:.4}", all.fov_accuracy());
    // The angle `robot_in_fov` is judged from is as good as the gaze it comes from.
    let angle = all.view_angle.median();
    println!("seeds {seeds:?}: robot_view_angle_deg error median {angle:.1} / p90 {:.1}", all.view_angle.p90());
    assert!(angle <= all.gaze.median() + 1.0, "seeds {seeds:?}: robot_view_angle_deg median error {angle}");
    assert!(all.position_m.median() <= 0.08, "seeds {seeds:?}: position median {}", all.position_m.median());
    // The reported sigmas are not overconfident: a normal error lies within two sigmas 95.4 %
    // of the time (within one, 68.3 %). The simulated keypoints are cleaner than a real
    // network's, so a sigma too small here would be more so on a robot.
    for (what, z) in [("torso", &all.torso_z), ("gaze", &all.gaze_z)] {
        let (one, two) = (z.share_within(1.0), z.share_within(2.0));
        assert!(one >= 0.683 && two >= 0.95, "seeds {seeds:?}: {what} errors within 1 / 2 sigma {one:.3} / {two:.3}");
    }
    for (scene, s) in SCENES.iter().zip(scenes) {
        // Per scene and per seed: at most one ID switch.
        let name = scene.name;
        assert!(
            s.worst_scene_switches <= 1,
            "seeds {seeds:?}: {name}: {} ID switches in one run",
            s.worst_scene_switches
        );
        assert!(s.coverage() >= 0.85, "seeds {seeds:?}: {name}: coverage {:.3}", s.coverage());
        // Per scene, where the robot is not within a few degrees of the edge of the person's
        // field of view, the 97 % field-of-view accuracy holds; at the edge (up to 11 % of a
        // scene's frames) a few degrees of gaze error flip the answer.
        let clear = s.fov_clear_of_edge.share();
        assert!(clear >= 0.97, "seeds {seeds:?}: {name}: field-of-view accuracy clear of the edge {clear:.4}");
    }
}

/// The bar is not a property of one lucky pair of seeds: it holds on two more.
#[test]
fn the_bar_holds_on_more_held_out_seeds() {
    for seeds in MORE_HELD_OUT_SEEDS {
        let scenes = scores_over(&seeds);
        let (table, all) = table(&scenes);
        println!("seeds {seeds:?}\n{table}");
        assert_meets_the_bar(&scenes, &all, &seeds);
    }
}

#[test]
fn the_hard_cases_are_each_right() {
    let s = |name: &str| &held_out()[SCENES.iter().position(|s| s.name == name).expect("scene exists")];
    // The torso that does not face where the person walks.
    for name in
        ["walking backwards, facing the robot", "side-steps facing the robot", "walking past, turned towards the robot"]
    {
        assert!(s(name).torso.p90() <= 20.0, "{name}: torso p90 {}", s(name).torso.p90());
        assert!(s(name).fov_accuracy() >= 0.95, "{name}: FOV {}", s(name).fov_accuracy());
    }
    // Far people are seen and placed.
    let far = s("people at 4-7 m");
    assert!(far.coverage() >= 0.95 && far.position_m.median() <= 0.15, "{far:?}");
    // Close up, head and shoulders only: a gaze on most frames.
    let close = s("close: head and shoulders only");
    assert!(close.gaze.n() as f64 >= 0.9 * close.present as f64, "{} gazes of {}", close.gaze.n(), close.present);
    // Leaving and coming back to the same spot keeps the ID.
    assert_eq!(s("leaving the view and coming back").id_switches, 0);
    assert_eq!(s("crossing at the same distance, 0.4 m apart").id_switches, 0);
}

#[test]
#[ignore = "the scores on the tuning seeds: cargo test --test it tuning_scores -- --ignored --nocapture"]
fn tuning_scores() {
    let (table, _) = table(&scores_over(&TUNING_SEEDS));
    println!("{table}");
}
