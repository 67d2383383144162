//! The `lidarmap` binary end to end: simulated scans on disk, the real process, its streams and
//! exit status.

use lidarmap::geometry::Pose2;
use lidarmap::io::to_csv_string;
use lidarmap::map::simulate_mounted_scan;
use lidarmap::scan::Mount;
use lidarmap::sim::{simulate_scan, SensorModel, WorldKind};
use rand::SeedableRng;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Seed of the simulated scans.
const SEED: u64 = 7;
/// Largest translation error of a recovered pose [m].
const TOL_M: f64 = 0.05;
/// Largest rotation error of a recovered pose [deg].
const TOL_DEG: f64 = 0.5;
/// The room's sensors registered: 0 and 2 share most of the room.
const SENSOR_A: usize = 0;
const SENSOR_B: usize = 2;
/// Exit status for bad input.
const EXIT_BAD_INPUT: i32 = 2;

fn lidarmap(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lidarmap"))
        .args(args)
        .output()
        .expect("the lidarmap binary runs")
}

fn stdout(o: &Output) -> String {
    String::from_utf8(o.stdout.clone()).expect("stdout is UTF-8")
}

fn stderr(o: &Output) -> String {
    String::from_utf8(o.stderr.clone()).expect("stderr is UTF-8")
}

fn path_str(p: &Path) -> &str {
    p.to_str().expect("temp paths are UTF-8")
}

/// Scans of sensors [`SENSOR_A`] and [`SENSOR_B`] of the room written as CSV into `dir`, and the true `a_from_b`.
fn room_pair(dir: &Path) -> (PathBuf, PathBuf, Pose2) {
    let scenario = WorldKind::Room.scenario();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(SEED);
    let model = SensorModel::utm30lx();
    let (_, world_from_a) = &scenario.sensors[SENSOR_A];
    let (_, world_from_b) = &scenario.sensors[SENSOR_B];
    let a = simulate_scan(&scenario.world, world_from_a, &model, &[], &mut rng);
    let b = simulate_scan(&scenario.world, world_from_b, &model, &[], &mut rng);
    let (path_a, path_b) = (dir.join("a.csv"), dir.join("b.csv"));
    std::fs::write(&path_a, to_csv_string(&a)).unwrap();
    std::fs::write(&path_b, to_csv_string(&b)).unwrap();
    (path_a, path_b, world_from_a.inverse() * *world_from_b)
}

/// The `pose` object of `register --json` (x, y [m], theta_deg [deg]).
fn json_pose(pose: &Value) -> Pose2 {
    let num = |k: &str| {
        pose[k]
            .as_f64()
            .unwrap_or_else(|| panic!("no pose.{k} in {pose}"))
    };
    Pose2::new(num("x"), num("y"), num("theta_deg").to_radians())
}

/// Asserts a failed run: status 2, nothing on stdout, one `lidarmap: ` line on stderr; returns it.
fn assert_bad_input(o: &Output) -> String {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(EXIT_BAD_INPUT), "stderr: {err}");
    assert!(o.stdout.is_empty(), "stdout: {}", stdout(o));
    assert_eq!(err.lines().count(), 1, "stderr: {err}");
    assert!(err.starts_with("lidarmap: "), "stderr: {err}");
    err
}

#[test]
fn register_json_recovers_the_simulated_pose() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b, truth) = room_pair(dir.path());
    let o = lidarmap(&[
        "register",
        path_str(&a),
        path_str(&b),
        "--json",
        "--threads",
        "2",
    ]);
    assert_eq!(o.status.code(), Some(0), "stderr: {}", stderr(&o));
    let out = stdout(&o);
    let values: Vec<Value> = serde_json::Deserializer::from_str(&out)
        .into_iter::<Value>()
        .collect::<Result<_, _>>()
        .expect("stdout is JSON");
    assert_eq!(values.len(), 1, "stdout: {out}");
    let v = &values[0];
    let keys = [
        "status",
        "pose",
        "score",
        "match_score",
        "overlap",
        "violation_ratio",
        "covariance",
        "time_ms",
        "alternatives",
        "diagnostics",
    ];
    let object = v.as_object().expect("one JSON object");
    assert_eq!(object.len(), keys.len(), "{out}");
    for key in keys {
        assert!(object.contains_key(key), "no {key:?} in {out}");
    }
    for key in [
        "segments",
        "edge_points",
        "hypotheses",
        "refined",
        "iterations",
    ] {
        assert!(
            v["diagnostics"].get(key).is_some(),
            "no diagnostics.{key} in {out}"
        );
    }
    assert_eq!(v["diagnostics"]["segments"].as_array().unwrap().len(), 2);
    let cov = v["covariance"].as_array().unwrap();
    assert!(cov.len() == 3 && cov.iter().all(|r| r.as_array().unwrap().len() == 3));
    assert_eq!(v["status"], "matched", "{out}");
    let pose = &v["pose"];
    let (dt, dr) = json_pose(pose).distance_to(&truth);
    let dr = dr.to_degrees();
    assert!(
        dt < TOL_M && dr < TOL_DEG,
        "pose {pose} vs truth {truth:?}: {dt} m, {dr}°"
    );
    assert!(v["time_ms"].as_f64().unwrap() > 0.0);
}

/// `lidarmap bench accuracy` on a few pairs of the bundled worlds only (`no_data`: an empty
/// folder), with `more` arguments.
fn small_bench(no_data: &Path, more: &[&str]) -> Output {
    let mut args = vec![
        "bench",
        "accuracy",
        "--data",
        path_str(no_data),
        "--placements",
        "3",
        "--per-band",
        "1",
    ];
    args.extend_from_slice(more);
    lidarmap(&args)
}

/// The "N pairs from M sources, seed(s) …, T threads" line of a pair report.
fn report_counts(o: &Output) -> (usize, String) {
    assert!(o.status.success(), "stderr: {}", stderr(o));
    let out = stdout(o);
    let line = out
        .lines()
        .find(|l| l.contains(" pairs from "))
        .unwrap_or_else(|| panic!("{out}"))
        .to_string();
    (line.split(' ').next().unwrap().parse().unwrap(), line)
}

#[test]
fn bench_pools_the_pairs_of_several_seeds_on_the_threads_asked_for() {
    let dir = tempfile::tempdir().unwrap();
    let empty = dir.path().join("no-data");
    std::fs::create_dir(&empty).unwrap();
    let run =
        |seeds: &str| report_counts(&small_bench(&empty, &["--threads", "1", "--seed", seeds]));
    let (one, line) = run("1");
    assert!(line.contains("seed 1, 1 threads"), "{line}");
    let (two, _) = run("2");
    let (both, line) = run("1,2");
    assert!(line.contains("seeds 1, 2, 1 threads"), "{line}");
    assert!(one > 0 && two > 0);
    assert_eq!(both, one + two);
}

#[test]
fn bench_export_writes_the_pairs_counted_against_and_each_reruns_to_its_listed_error() {
    let dir = tempfile::tempdir().unwrap();
    let (empty, out) = (dir.path().join("no-data"), dir.path().join("export"));
    std::fs::create_dir(&empty).unwrap();
    // Every answer undetermined, so every overlapping pair is `ambiguous` with a pose: counted
    // against the registration, exported, and rerun below.
    let config = dir.path().join("strict.toml");
    std::fs::write(&config, "[decision]\nmax_position_std_m = 0.0001\n").unwrap();
    let o = small_bench(
        &empty,
        &["--config", path_str(&config), "--export", path_str(&out)],
    );
    assert!(o.status.success(), "stderr: {}", stderr(&o));
    let listing = std::fs::read_to_string(out.join("pairs.md")).unwrap();
    // | # | source | overlap | status | error m | error ° | truth x | truth y | truth θ | mounts |
    let rows: Vec<Vec<String>> = listing
        .lines()
        .filter(|l| l.starts_with("| ") && l[2..].starts_with(|c: char| c.is_ascii_digit()))
        .map(|l| l.split('|').map(|c| c.trim().to_string()).collect())
        .collect();
    assert!(rows.len() >= 5, "{listing}");
    for row in &rows {
        assert!(
            ["ambiguous", "no_match"].contains(&row[4].as_str()),
            "{listing}"
        );
        assert!(
            row[3].parse::<f64>().unwrap() > 0.0,
            "zero overlap is not counted against"
        );
    }
    for row in rows.iter().filter(|r| r[4] == "ambiguous").take(3) {
        let sub = out.join(format!("pair-{:03}", row[1].parse::<usize>().unwrap()));
        let site = std::fs::read_to_string(sub.join("site.toml")).unwrap();
        assert!(site.contains("max_position_std_m = 0.0001"), "{site}");
        let o = lidarmap(&[
            "register",
            path_str(&sub.join("a.csv")),
            path_str(&sub.join("b.csv")),
            "--config",
            path_str(&config),
            "--json",
        ]);
        assert!(o.status.success(), "stderr: {}", stderr(&o));
        let v: Value = serde_json::from_str(&stdout(&o)).unwrap();
        assert_eq!(v["status"], "ambiguous");
        let got = json_pose(&v["pose"]);
        let num = |k: usize| row[k].parse::<f64>().unwrap();
        let truth = Pose2::new(num(7), num(8), num(9).to_radians());
        let (dt, dr) = got.distance_to(&truth);
        // The listing rounds the truth to 0.1 mm and 0.001°, the errors to 1 mm and 0.01°.
        assert!((dt - num(5)).abs() < 2e-3, "{dt} against {}", row[5]);
        assert!(
            (dr.to_degrees() - num(6)).abs() < 0.02,
            "{} against {}",
            dr.to_degrees(),
            row[6]
        );
    }
}

#[test]
fn register_draws_the_pair_and_keeps_stdout_one_json_object() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b, _) = room_pair(dir.path());
    let svg = dir.path().join("pair.svg");
    let o = lidarmap(&[
        "register",
        path_str(&a),
        path_str(&b),
        "--json",
        "--svg",
        path_str(&svg),
    ]);
    assert_eq!(o.status.code(), Some(0), "stderr: {}", stderr(&o));
    let v: Value = serde_json::from_str(stdout(&o).trim()).expect("stdout is one JSON object");
    assert_eq!(v["status"], "matched");
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.starts_with("<svg") && text.trim_end().ends_with("</svg>"));
    assert!(
        text.contains("matched: B at ("),
        "{}",
        &text[..text.len().min(400)]
    );
    assert!(text.contains("A: a.csv") && text.contains("B: b.csv"));
    // An SVG that cannot be written is a clear error, exit status 2, nothing on stdout.
    let nowhere = dir.path().join("missing-dir").join("pair.svg");
    let o = lidarmap(&[
        "register",
        path_str(&a),
        path_str(&b),
        "--svg",
        path_str(&nowhere),
    ]);
    assert_bad_input(&o);
    assert!(stderr(&o).contains("missing-dir"), "{}", stderr(&o));
}

#[test]
fn register_projects_tilted_sensors_it_is_told_of() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = WorldKind::Room.scenario();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(SEED);
    let model = SensorModel::utm30lx();
    let (_, world_from_a) = &scenario.sensors[SENSOR_A];
    let (_, world_from_b) = &scenario.sensors[SENSOR_B];
    let (mount_a, mount_b) = (
        Mount {
            height_m: Some(2.0),
            pitch_rad: 10f64.to_radians(),
        },
        Mount {
            height_m: Some(2.4),
            pitch_rad: 12f64.to_radians(),
        },
    );
    let mut scan =
        |pose, mount| simulate_mounted_scan(&scenario.world, pose, mount, &model, &[], &mut rng);
    let a = scan(world_from_a, &mount_a);
    let b = scan(world_from_b, &mount_b);
    let truth = world_from_a.inverse() * *world_from_b;
    let (path_a, path_b) = (dir.path().join("a.csv"), dir.path().join("b.csv"));
    std::fs::write(&path_a, to_csv_string(&a)).unwrap();
    std::fs::write(&path_b, to_csv_string(&b)).unwrap();
    let register = |mounts: &[&str]| {
        let mut args = vec!["register", path_str(&path_a), path_str(&path_b), "--json"];
        args.extend_from_slice(mounts);
        let o = lidarmap(&args);
        assert_eq!(o.status.code(), Some(0), "stderr: {}", stderr(&o));
        let v: Value = serde_json::from_str(stdout(&o).trim()).unwrap();
        let error = (v["status"] == "matched").then(|| json_pose(&v["pose"]).distance_to(&truth));
        (v, error)
    };
    let told = [
        "--height-a",
        "2.0",
        "--pitch-a",
        "10",
        "--height-b",
        "2.4",
        "--pitch-b",
        "12",
    ];
    let (v, error) = register(&told);
    let (dt, dr) = error.unwrap_or_else(|| panic!("not matched: {v}"));
    assert!(
        dt < TOL_M && dr.to_degrees() < TOL_DEG,
        "{dt} m, {}°",
        dr.to_degrees()
    );
    // Taken for level sensors, their floor hits are walls and their walls too long.
    let (v, error) = register(&[]);
    assert!(
        error.is_none_or(|(dt, dr)| dt > TOL_M || dr.to_degrees() > TOL_DEG),
        "{v}"
    );
    // A pitch past the limit is a clear error.
    let o = lidarmap(&[
        "register",
        path_str(&path_a),
        path_str(&path_b),
        "--pitch-b",
        "-75",
    ]);
    let err = assert_bad_input(&o);
    assert!(err.contains("--pitch-b: -75° is not in"), "{err}");
}

#[test]
fn register_near_searches_only_the_region_it_is_given() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b, truth) = room_pair(dir.path());
    let run = |near: &Pose2| {
        let near = format!("{},{},{}", near.x, near.y, near.theta.to_degrees());
        let o = lidarmap(&[
            "register",
            path_str(&a),
            path_str(&b),
            "--json",
            "--near",
            &near,
        ]);
        assert_eq!(o.status.code(), Some(0), "stderr: {}", stderr(&o));
        serde_json::from_str::<Value>(stdout(&o).trim()).expect("one JSON object")
    };
    // Half a metre and 10° off: found, to the sensor's noise.
    let v = run(&(truth * Pose2::new(0.4, 0.3, 10f64.to_radians())));
    assert_eq!(v["status"], "matched", "{v}");
    let (dt, dr) = json_pose(&v["pose"]).distance_to(&truth);
    assert!(
        dt < TOL_M && dr.to_degrees() < TOL_DEG,
        "{dt} m, {}°",
        dr.to_degrees()
    );
    // 3 m off, outside the default 1 m: not found there.
    let v = run(&(truth * Pose2::new(3.0, 0.0, 0.0)));
    assert_ne!(v["status"], "matched", "{v}");
    if let Some(pose) = v["pose"].as_object().map(|_| json_pose(&v["pose"])) {
        assert!(pose.distance_to(&truth).0 > 1.0, "{v}");
    }
    // A region needs all three numbers.
    let o = lidarmap(&["register", path_str(&a), path_str(&b), "--near", "1,2"]);
    assert_eq!(o.status.code(), Some(EXIT_BAD_INPUT));
    assert!(stderr(&o).contains("is not X,Y,DEG"), "{}", stderr(&o));
}

#[test]
fn register_summary_is_human_readable() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b, _) = room_pair(dir.path());
    let o = lidarmap(&["register", path_str(&a), path_str(&b)]);
    assert_eq!(o.status.code(), Some(0), "stderr: {}", stderr(&o));
    let out = stdout(&o);
    for part in [
        "status:    matched",
        "pose:",
        "1σ:",
        "score:",
        "features:",
        "time:",
    ] {
        assert!(out.contains(part), "no {part:?} in:\n{out}");
    }
}

#[test]
fn bad_csv_names_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.csv");
    std::fs::write(
        &bad,
        "angle_deg,range_m\n0,1.0\n1,1.1\n2,1.2\n3,oops\n4,1.3\n",
    )
    .unwrap();
    let good = room_pair(dir.path()).0;
    let o = lidarmap(&["register", path_str(&good), path_str(&bad), "--json"]);
    let err = assert_bad_input(&o);
    assert!(err.contains("bad.csv:5:"), "stderr: {err}");
    assert!(err.contains("scan B"), "stderr: {err}");
}

#[test]
fn missing_file_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nowhere.csv");
    let o = lidarmap(&["features", path_str(&missing), "-o", "x.svg"]);
    let err = assert_bad_input(&o);
    assert!(err.contains(path_str(&missing)), "stderr: {err}");
    // The operating system's reason appears once, not once per level of the error chain.
    let reason = std::io::Error::from(std::io::ErrorKind::NotFound).to_string();
    assert!(err.matches(&reason).count() <= 1, "stderr: {err}");
}

#[test]
fn default_config_round_trips_and_unknown_keys_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let o = lidarmap(&["config", "--defaults"]);
    assert_eq!(o.status.code(), Some(0));
    let defaults = dir.path().join("defaults.toml");
    std::fs::write(&defaults, stdout(&o)).unwrap();
    let o = lidarmap(&["config", "--check", path_str(&defaults)]);
    assert_eq!(o.status.code(), Some(0), "stderr: {}", stderr(&o));
    assert_eq!(stdout(&o), "ok\n");

    let scan = room_pair(dir.path()).0;
    let svg = dir.path().join("a.svg");
    let args = ["features", path_str(&scan), "-o", path_str(&svg)];
    let o = lidarmap(&[&args[..], &["--config", path_str(&defaults)]].concat());
    assert_eq!(o.status.code(), Some(0), "stderr: {}", stderr(&o));

    let typo = dir.path().join("typo.toml");
    std::fs::write(
        &typo,
        "[refine]\nmax_iterations = 3\n\n[score]\nbeat = 0.4\n",
    )
    .unwrap();
    let o = lidarmap(&["config", "--check", path_str(&typo)]);
    let err = assert_bad_input(&o);
    assert!(
        err.contains("typo.toml:5:") && err.contains("beat"),
        "stderr: {err}"
    );
    let o = lidarmap(&[&args[..], &["--config", path_str(&typo)]].concat());
    let err = assert_bad_input(&o);
    assert!(
        err.contains("typo.toml:5:") && err.contains("beat"),
        "stderr: {err}"
    );

    let out_of_range = dir.path().join("range.toml");
    std::fs::write(&out_of_range, "[score]\nbeta = 3.0\n").unwrap();
    let err = assert_bad_input(&lidarmap(&["config", "--check", path_str(&out_of_range)]));
    assert!(
        err.contains("range.toml") && err.contains("score.beta"),
        "stderr: {err}"
    );
}

#[test]
fn features_writes_an_svg() {
    let dir = tempfile::tempdir().unwrap();
    let scan = room_pair(dir.path()).0;
    let svg = dir.path().join("features.svg");
    let o = lidarmap(&["features", path_str(&scan), "-o", path_str(&svg)]);
    assert_eq!(o.status.code(), Some(0), "stderr: {}", stderr(&o));
    let out = stdout(&o);
    assert_eq!(out.lines().count(), 1, "{out}");
    assert!(
        out.contains("segments") && out.contains("edge points"),
        "{out}"
    );
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.starts_with("<svg"), "{}", &text[..text.len().min(200)]);
    assert!(text.trim_end().ends_with("</svg>"));
    assert!(text.contains(r#"<line class="segment""#));
}

#[test]
fn usage_errors_exit_2() {
    let o = lidarmap(&["register", "only-one.csv"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(o.stdout.is_empty());
    let o = lidarmap(&["config"]);
    assert_eq!(o.status.code(), Some(2));
    let o = lidarmap(&["register", "a.csv", "b.csv", "--threads", "0"]);
    assert_eq!(o.status.code(), Some(2));
}

/// `lidarmap … | head`: a reader that went away ends the command quietly, with status 0, as it
/// would `cat`; stdout here is a pipe whose reader is gone before the process starts, so its
/// first write fails.
#[test]
fn a_closed_stdout_ends_the_command_quietly() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b, _) = room_pair(dir.path());
    for args in [
        vec!["config", "--defaults"],
        vec!["register", path_str(&a), path_str(&b)],
        vec!["register", path_str(&a), path_str(&b), "--json"],
    ] {
        let (reader, writer) = std::io::pipe().unwrap();
        drop(reader);
        let o = Command::new(env!("CARGO_BIN_EXE_lidarmap"))
            .args(&args)
            .stdout(writer)
            .output()
            .expect("the lidarmap binary runs");
        assert_eq!(o.status.code(), Some(0), "{args:?}: {}", stderr(&o));
        assert!(o.stderr.is_empty(), "{args:?}: {}", stderr(&o));
    }
}

/// An emulated UTM-30LX-EW (room, sensor 0, two walking people) serving 2 ms scans.
fn scip_emulator(
    faults: lidarmap::capture::emulator::Faults,
) -> lidarmap::capture::emulator::Emulator {
    use lidarmap::capture::emulator::{Emulator, EmulatorConfig};
    let mut config = EmulatorConfig::simulated(WorldKind::Room, 0, 6, 2, SEED).unwrap();
    config.scan_period = std::time::Duration::from_millis(2);
    config.faults = faults;
    Emulator::start(config).unwrap()
}

#[test]
fn capture_writes_the_median_or_every_scan_and_stops_the_laser() {
    use lidarmap::io::{read_scan, read_scans, ReadOptions};
    use lidarmap::scan::fuse_median;
    let emu = scip_emulator(Default::default());
    let dir = tempfile::tempdir().unwrap();
    let (median, all) = (dir.path().join("l1.csv"), dir.path().join("all.csv"));
    let url = emu.url();
    let o = lidarmap(&["capture", &url, "-n", "6", "-o", path_str(&median)]);
    assert_eq!(o.status.code(), Some(0), "stderr: {}", stderr(&o));
    let out = stdout(&o);
    let want = format!(
        "{}: median of 6 scans from UTM-30LX-EW (emulated): 1081 beams, ",
        median.display()
    );
    assert!(out.starts_with(&want), "{out}");
    let o = lidarmap(&["capture", &url, "-n", "6", "-o", path_str(&all), "--all"]);
    assert_eq!(o.status.code(), Some(0), "stderr: {}", stderr(&o));
    assert!(stdout(&o).contains("6 scans from UTM-30LX-EW (emulated) over 0.010 s"));
    // Every scan reads back from the stamped file, and their median is the fused file's.
    let scans: Vec<_> = read_scans(&all, &ReadOptions::default())
        .unwrap()
        .into_iter()
        .map(|s| s.scan)
        .collect();
    assert_eq!(scans.len(), 6);
    let (fused, _) = fuse_median(&scans).unwrap();
    let written = read_scan(&median, &ReadOptions::default()).unwrap();
    assert_eq!(written.len(), 1081);
    assert_eq!(written.valid_count(), fused.valid_count());
    for (a, b) in written.ranges_m().iter().zip(fused.ranges_m()) {
        assert!(a == b || (a.is_nan() && b.is_nan()), "{a} vs {b}");
    }
    let text = std::fs::read_to_string(&median).unwrap();
    assert!(
        text.starts_with(&format!("# lidarmap capture {url} -n 6 (MD)\n")),
        "{text}"
    );
    assert!(text.contains("# PP: UTM-30LX-EW: DMIN 23 mm, DMAX 60000 mm, ARES 1440"));
    // Both sessions ended with QT.
    let commands = emu.commands();
    assert_eq!(commands.iter().filter(|c| *c == "QT").count(), 2);
    assert_eq!(commands.last().map(String::as_str), Some("QT"));
}

#[test]
fn capture_errors_name_the_sensor_and_write_nothing() {
    use lidarmap::capture::emulator::{Faults, ScanLine};
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("l1.csv");
    let corrupt = scip_emulator(Faults {
        corrupt_checksum: Some(ScanLine { scan: 1, line: 7 }),
        ..Default::default()
    });
    let o = lidarmap(&["capture", &corrupt.url(), "-n", "3", "-o", path_str(&out)]);
    let err = assert_bad_input(&o);
    let want = format!(
        "lidarmap: {}: MD0000108001003 (scan 2 of 3) reply, line 7: checksum expected",
        corrupt.url()
    );
    assert!(err.starts_with(&want), "{err}");
    assert!(!out.exists());
    assert!(corrupt.wait_for_command("QT", std::time::Duration::from_secs(5)));

    let silent = scip_emulator(Faults {
        silent_from: Some("MD".into()),
        ..Default::default()
    });
    let o = lidarmap(&[
        "capture",
        &silent.url(),
        "-n",
        "3",
        "-o",
        path_str(&out),
        "--timeout-ms",
        "100",
    ]);
    let err = assert_bad_input(&o);
    assert!(
        err.ends_with("MD0000108001003: no reply within 100 ms (timeout)\n"),
        "{err}"
    );
    assert!(!out.exists());

    let o = lidarmap(&["capture", "192.168.0.10", "-o", path_str(&out)]);
    let err = assert_bad_input(&o);
    assert!(
        err.contains("is not tcp://HOST[:PORT] or serial://DEVICE"),
        "{err}"
    );
    let o = lidarmap(&[
        "capture",
        "tcp://127.0.0.1:1",
        "-n",
        "0",
        "-o",
        path_str(&out),
    ]);
    let err = assert_bad_input(&o);
    assert!(err.contains("capture.scans"), "{err}");
}

// `inspect` and `convert`: the shared ROS bag, an MCAP written here, corrupt input.

use lidarmap::io::{read_scans, Endian, LaserScanMsg, ReadOptions};
use std::collections::BTreeMap;

/// The shared ROS 1 bag (`../shared/data/…` beside the repository), or `None` with a message.
fn demo_bag() -> Option<PathBuf> {
    let path = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/data/hokuyo-urg04lx-laser-scan-matcher-demo/demo.bag"
    ));
    if path.is_file() {
        Some(path.to_path_buf())
    } else {
        eprintln!("skipped: no demo bag at {}", path.display());
        None
    }
}

/// An MCAP with a `/scan` LaserScan topic of `n` messages (10 Hz, 5 beams) and an `/odom`
/// topic; each message's stamp is `100 + i/10` s.
fn scan_mcap(path: &Path, n: u32) {
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Lz4))
        .create(std::io::Cursor::new(Vec::new()))
        .unwrap();
    let schema = w
        .add_schema("sensor_msgs/msg/LaserScan", "ros2msg", b"")
        .unwrap();
    let scan = w
        .add_channel(schema, "/scan", "cdr", &BTreeMap::new())
        .unwrap();
    let other = w
        .add_schema("nav_msgs/msg/Odometry", "ros2msg", b"")
        .unwrap();
    let odom = w
        .add_channel(other, "/odom", "cdr", &BTreeMap::new())
        .unwrap();
    for i in 0..n {
        let msg = LaserScanMsg {
            stamp_sec: 100,
            stamp_nanosec: i * 100_000_000,
            frame_id: "laser".into(),
            angle_min_rad: -1.0,
            angle_max_rad: 1.0,
            angle_increment_rad: 0.5,
            time_increment_s: 0.0,
            scan_time_s: 0.1,
            range_min_m: 0.1,
            range_max_m: 10.0,
            ranges_m: vec![1.0 + 0.01 * i as f32, 2.0, f32::NAN, 4.0, 20.0],
            intensities: vec![],
        };
        for (channel_id, data) in [(scan, msg.to_cdr(Endian::Little)), (odom, vec![0, 1, 0, 0])] {
            let header = mcap::records::MessageHeader {
                channel_id,
                sequence: i,
                log_time: u64::from(i),
                publish_time: 0,
            };
            w.write_to_known_channel(&header, &data).unwrap();
        }
    }
    w.finish().unwrap();
    std::fs::write(path, w.into_inner().into_inner()).unwrap();
}

#[test]
fn inspect_lists_the_demo_bag_topics() {
    let Some(bag) = demo_bag() else { return };
    let o = lidarmap(&["inspect", path_str(&bag)]);
    assert_eq!(o.status.code(), Some(0), "stderr: {}", stderr(&o));
    let out = stdout(&o);
    assert!(out.contains("ROS 1 bag"), "{out}");
    assert!(
        out.contains("/scan: sensor_msgs/LaserScan, 360 messages"),
        "{out}"
    );
    assert!(out.contains("681 beams, FOV 239.0"), "{out}");
    assert!(out.contains(" Hz, 35."), "{out}");
}

#[test]
fn inspect_and_convert_an_mcap() {
    let dir = tempfile::tempdir().unwrap();
    let mcap_path = dir.path().join("scans.mcap");
    scan_mcap(&mcap_path, 4);
    let o = lidarmap(&["inspect", path_str(&mcap_path)]);
    assert_eq!(o.status.code(), Some(0), "stderr: {}", stderr(&o));
    let out = stdout(&o);
    assert!(out.contains("2 topics"), "{out}");
    assert!(
        out.contains("/odom: nav_msgs/msg/Odometry, 4 messages"),
        "{out}"
    );
    assert!(
        out.contains("/scan: sensor_msgs/msg/LaserScan, 4 messages"),
        "{out}"
    );
    assert!(
        out.contains(
            "5 beams, FOV 114.59°, increment 28.6479°, ranges 0.100–10.000 m, 10.00 Hz, 0.300 s"
        ),
        "{out}"
    );

    // Every scan, stamped: the CSV reads back as the same scans.
    let csv = dir.path().join("all.csv");
    let o = lidarmap(&["convert", path_str(&mcap_path), path_str(&csv)]);
    assert_eq!(o.status.code(), Some(0), "stderr: {}", stderr(&o));
    assert!(stdout(&o).contains("4 scans"), "{}", stdout(&o));
    let original = read_scans(&mcap_path, &ReadOptions::default()).unwrap();
    let back = read_scans(&csv, &ReadOptions::default()).unwrap();
    assert_eq!(back.len(), 4);
    for (a, b) in original.iter().zip(&back) {
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(a.scan.ranges_m()), bits(b.scan.ranges_m()));
        for (x, y) in a.scan.bearings_rad().iter().zip(b.scan.bearings_rad()) {
            assert!((x - y).abs() < 1e-12, "{x} vs {y}");
        }
    }
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(
        text.contains("\n100,"),
        "stamps are the messages' [s]:\n{text}"
    );

    // One scan by index, or all fused, with the topic named.
    let one = dir.path().join("one.csv");
    let o = lidarmap(&[
        "convert",
        path_str(&mcap_path),
        path_str(&one),
        "--topic",
        "/scan",
        "--index",
        "2",
    ]);
    assert_eq!(o.status.code(), Some(0), "stderr: {}", stderr(&o));
    let scans = read_scans(&one, &ReadOptions::default()).unwrap();
    assert_eq!(scans.len(), 1);
    assert_eq!(
        scans[0].scan.range(0),
        Some(f64::from(1.0 + 0.01 * 2.0_f32))
    );
    let fused = dir.path().join("fused.csv");
    let o = lidarmap(&[
        "convert",
        path_str(&mcap_path),
        path_str(&fused),
        "--all-fused",
        "--window",
        "0:0.25",
    ]);
    assert_eq!(o.status.code(), Some(0), "stderr: {}", stderr(&o));
    let scans = read_scans(&fused, &ReadOptions::default()).unwrap();
    assert_eq!(
        scans[0].scan.range(0),
        Some(f64::from(1.0 + 0.01 * 1.0_f32)),
        "the median of 1.00, 1.01 and 1.02 m (all four scans: 1.015 m)"
    );

    // The features command takes the topic and a window too.
    let svg = dir.path().join("f.svg");
    let o = lidarmap(&[
        "features",
        path_str(&mcap_path),
        "-o",
        path_str(&svg),
        "--topic",
        "/scan",
        "--window",
        "0:1",
    ]);
    assert_eq!(o.status.code(), Some(0), "stderr: {}", stderr(&o));
}

#[test]
fn inspect_and_convert_reject_corrupt_files_with_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let mcap_path = dir.path().join("scans.mcap");
    scan_mcap(&mcap_path, 4);
    let bytes = std::fs::read(&mcap_path).unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let out = dir.path().join("out.csv");
    for args in [
        vec!["inspect", path_str(&cut)],
        vec!["convert", path_str(&cut), path_str(&out)],
    ] {
        let err = assert_bad_input(&lidarmap(&args));
        assert!(
            err.contains(&format!("{}: byte ", path_str(&cut))),
            "stderr: {err}"
        );
    }
    assert!(!out.exists(), "nothing written");
    // A missing topic names the ones there are.
    let o = lidarmap(&[
        "convert",
        path_str(&mcap_path),
        path_str(&out),
        "--topic",
        "/front",
    ]);
    let err = assert_bad_input(&o);
    assert!(
        err.contains("no topic /front in the file; laser scan topics: /scan"),
        "stderr: {err}"
    );
    assert!(!out.exists(), "nothing written");
    let o = lidarmap(&[
        "register",
        path_str(&mcap_path),
        path_str(&cut),
        "--topic-a",
        "/scan",
    ]);
    let err = assert_bad_input(&o);
    assert!(err.contains("scan B"), "stderr: {err}");
}
