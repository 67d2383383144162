//! `lidarmap demo` and `lidarmap map` end to end: the real process, its output folder, its exit
//! status.

use lidarmap::map::OUTPUT_FILES;
use serde_json::Value;
use std::path::Path;
use std::process::{Command, Output};

/// Largest placement error the demo may print [m] (issue 3: 5 cm).
const TOL_M: f64 = 0.05;

fn lidarmap(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lidarmap"))
        .args(args)
        .output()
        .expect("the lidarmap binary runs")
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8(bytes.to_vec()).expect("output is UTF-8")
}

fn path_str(p: &Path) -> &str {
    p.to_str().expect("temp paths are UTF-8")
}

fn poses(dir: &Path) -> Value {
    let json = std::fs::read_to_string(dir.join("poses.json")).expect("poses.json written");
    serde_json::from_str(&json).expect("poses.json is JSON")
}

/// The worst error the demo printed [m].
fn worst_error_m(stdout: &str) -> f64 {
    let line = stdout
        .lines()
        .find(|l| l.starts_with("error against the truth: worst "))
        .unwrap_or_else(|| panic!("no error line in\n{stdout}"));
    line["error against the truth: worst ".len()..]
        .split_whitespace()
        .next()
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("unparsable error line {line:?}"))
}

#[test]
fn demo_maps_the_floor_and_map_reruns_it_identically() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("demo");
    let o = lidarmap(&["demo", "--quiet", "-o", path_str(&out)]);
    let stdout = text(&o.stdout);
    assert!(o.status.success(), "{}{}", stdout, text(&o.stderr));
    assert!(stdout.contains("8 of 8 sensors placed"), "{stdout}");
    let worst = worst_error_m(&stdout);
    assert!(worst <= TOL_M, "worst error {worst} m:\n{stdout}");
    for file in OUTPUT_FILES.iter().chain(&["site.toml"]) {
        assert!(out.join(file).is_file(), "{file} not written");
    }
    let demo = poses(&out);
    let sensors = demo["sensors"].as_array().expect("a sensors array");
    assert_eq!(sensors.len(), 8);
    assert!(sensors.iter().all(|s| s["placed"] == Value::Bool(true)));

    // The site file the demo wrote maps to the same poses: same scans, same answer.
    let again = tmp.path().join("again");
    let site = out.join("site.toml");
    let o = lidarmap(&["map", path_str(&site), "--quiet", "-o", path_str(&again)]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(text(&o.stdout).contains("8 of 8 sensors placed"));
    assert_eq!(poses(&again)["sensors"], demo["sensors"]);
}

#[test]
fn demo_rough_poses_place_the_periodic_corridor_the_scans_alone_cannot() {
    let tmp = tempfile::tempdir().unwrap();
    let run = |extra: &[&str], dir: &str| {
        let out = tmp.path().join(dir);
        let mut args = vec![
            "demo",
            "--world",
            "corridor",
            "--quiet",
            "-o",
            path_str(&out),
        ];
        args.extend_from_slice(extra);
        let o = lidarmap(&args);
        assert!(o.status.success(), "{}", text(&o.stderr));
        (text(&o.stdout), out)
    };
    let (alone, _) = run(&[], "alone");
    assert!(!alone.contains("3 of 3 sensors placed"), "{alone}");
    let (rough, out) = run(&["--rough", "0.3,5"], "rough");
    assert!(rough.contains("3 of 3 sensors placed"), "{rough}");
    let worst = worst_error_m(&rough);
    assert!(worst <= TOL_M, "worst error {worst} m:\n{rough}");
    let site = std::fs::read_to_string(out.join("site.toml")).unwrap();
    assert!(
        site.contains("--rough 0.3,5") && site.contains("near = ["),
        "{site}"
    );
    let pairs = poses(&out)["pairs"].as_array().unwrap().clone();
    assert!(
        pairs.iter().all(|p| p["searched_near"].is_object()),
        "{pairs:?}"
    );
}

#[test]
fn bad_site_file_names_the_line_and_writes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let site = tmp.path().join("site.toml");
    std::fs::write(
        &site,
        "[[sensor]]\nname = \"L1\"\nscan = \"l1.csv\"\ncolour = 3\n",
    )
    .unwrap();
    let out = tmp.path().join("out");
    let o = lidarmap(&["map", path_str(&site), "--quiet", "-o", path_str(&out)]);
    assert_eq!(o.status.code(), Some(2));
    assert!(o.stdout.is_empty());
    let err = text(&o.stderr);
    assert!(err.contains("site.toml:4"), "{err}");
    assert!(err.contains("colour"), "{err}");
    assert!(!out.exists(), "an output folder was created");
}

#[test]
fn demo_refuses_a_sensor_count_the_world_lacks() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("demo");
    let o = lidarmap(&[
        "demo",
        "--world",
        "room",
        "--sensors",
        "9",
        "-o",
        path_str(&out),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o.stderr).contains("--sensors 9"),
        "{}",
        text(&o.stderr)
    );
    assert!(!out.exists(), "an output folder was created");
}
