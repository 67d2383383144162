//! Integration tests: sim. Hand-computed ray casts, noise statistics, PGM/YAML parsing, sensor
//! placement, the bundled worlds, and the real map_server maps in `../shared/data` (skipped when
//! that folder is absent).

use std::f64::consts::{FRAC_PI_2, PI};
use std::path::PathBuf;

use lidarmap::geometry::{unit, Point, Pose2, Vector};
use lidarmap::sim::{
    parse_pgm, place_wall_sensor, random_people, scan_overlap, simulate_scan, Cell, Circle,
    MapMetadata, OccupancyGrid, People, PgmError, PlacementParams, SensorModel, World, WorldKind,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Seed of every randomised test.
const SEED: u64 = 20240601;
/// Exact-geometry tolerance [m].
const EPS: f64 = 1e-9;

fn rng() -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(SEED)
}

use crate::data_dir;

/// The 10 × 7 m box of the hand-computed casts: walls at x = 0, x = 10, y = 0, y = 7.
fn box_world() -> World {
    let mut w = World::new();
    w.add_rectangle(Point::new(0.0, 0.0), Point::new(10.0, 7.0));
    w
}

#[test]
fn box_casts_by_hand() {
    let w = box_world();
    let model = SensorModel::utm30lx().noiseless();
    let scan = simulate_scan(&w, &Pose2::new(1.0, 2.0, 0.0), &model, &[], &mut rng());
    // Bearing 0 is beam 540 (−135° + 540·0.25°), +90° is beam 900.
    assert!((scan.bearings_rad()[540]).abs() < EPS);
    assert!((scan.bearings_rad()[900] - FRAC_PI_2).abs() < EPS);
    assert!((scan.range(540).unwrap() - 9.0).abs() < EPS);
    assert!((scan.range(900).unwrap() - 5.0).abs() < EPS);
    // −90°: 2 m to the south wall; −135°: the corner direction, 1/cos 45° = √2 to x = 0.
    assert!((scan.range(180).unwrap() - 2.0).abs() < EPS);
    assert!((scan.range(0).unwrap() - 2f64.sqrt()).abs() < EPS);
    // Turning the sensor turns the scan: heading +90°, bearing 0 now looks north.
    let turned = simulate_scan(
        &w,
        &Pose2::new(1.0, 2.0, FRAC_PI_2),
        &model,
        &[],
        &mut rng(),
    );
    assert!((turned.range(540).unwrap() - 5.0).abs() < EPS);
    assert_eq!(
        w.cast(&Point::new(1.0, 2.0), &Vector::new(1.0, 0.0), 8.0),
        None
    );
}

#[test]
fn circle_and_people_by_hand() {
    let mut w = box_world();
    w.add_circle(Circle {
        center: Point::new(6.0, 2.0),
        radius_m: 0.5,
    });
    let o = Point::new(1.0, 2.0);
    let east = Vector::new(1.0, 0.0);
    // Through the centre: |c − o| − r = 5 − 0.5.
    assert!((w.cast(&o, &east, 30.0).unwrap() - 4.5).abs() < EPS);
    // A ray at height 2.4 hits at x = 6 − √(0.25 − 0.16) = 5.7.
    let hit = w.cast(&Point::new(1.0, 2.4), &east, 30.0).unwrap();
    assert!((hit - 4.7).abs() < EPS);
    // A person in front of the pillar.
    let person = Circle {
        center: Point::new(3.0, 2.0),
        radius_m: 0.25,
    };
    assert!((w.cast_with(&o, &east, 30.0, &[person]).unwrap() - 1.75).abs() < EPS);
}

/// 5 × 5 cells of 1 m, column 3 occupied except an unknown cell in row 1.
fn tiny_grid() -> World {
    let rows = [".....", "...?.", "...#.", "...#.", "...#."];
    let cells = rows
        .iter()
        .flat_map(|r| {
            r.chars().map(|c| match c {
                '#' => Cell::Occupied,
                '?' => Cell::Unknown,
                _ => Cell::Free,
            })
        })
        .collect();
    World::from_grid(OccupancyGrid::new(5, 5, 1.0, Pose2::IDENTITY, cells).unwrap())
}

#[test]
fn grid_dda_by_hand() {
    let w = tiny_grid();
    let east = Vector::new(1.0, 0.0);
    // Row 2 (centre y = 2.5): the ray enters the occupied column at x = 3.
    assert!((w.cast(&Point::new(0.5, 2.5), &east, 30.0).unwrap() - 2.5).abs() < EPS);
    // Diagonal from (0.5, 0.2) at 45° (y = x − 0.3): enters occupied cell (3, 2) at x = 3.
    let d = unit(PI / 4.0);
    let t = w.cast(&Point::new(0.5, 0.2), &d, 30.0).unwrap();
    assert!((t - 2.5 * 2f64.sqrt()).abs() < EPS);
    // Row 1 from the top (centre y = 3.5) is unknown in column 3: no return, and nothing beyond.
    assert_eq!(w.cast(&Point::new(0.5, 3.5), &east, 30.0), None);
    // The top row is free throughout: the ray leaves the grid.
    assert_eq!(w.cast(&Point::new(0.5, 4.5), &east, 30.0), None);
    // Out of range.
    assert_eq!(w.cast(&Point::new(0.5, 2.5), &east, 2.0), None);
    // From outside the grid, westward into column 4 then 3.
    let t = w
        .cast(&Point::new(7.0, 0.5), &Vector::new(-1.0, 0.0), 30.0)
        .unwrap();
    assert!((t - 3.0).abs() < EPS);
    assert!(w.is_free(&Point::new(1.5, 1.5), 0.4));
    assert!(!w.is_free(&Point::new(2.8, 1.5), 0.4));
    assert!(!w.is_free(&Point::new(3.5, 3.5), 0.0), "unknown cell");
    assert!(!w.is_free(&Point::new(-1.0, 1.0), 0.0), "outside the grid");
}

/// Sample standard deviation of `n` noisy ranges to a wall at `d` metres.
fn range_std(d: f64, scans: usize) -> f64 {
    let mut w = World::new();
    // A circle of radius d around the sensor: every beam's true range is d.
    let sides = 720;
    let ring: Vec<Point> = (0..sides)
        .map(|k| Point::from(unit(k as f64 * std::f64::consts::TAU / sides as f64) * d))
        .collect();
    w.add_polygon(&ring);
    let model = SensorModel::utm30lx();
    let mut rng = rng();
    let mut errors = Vec::new();
    for _ in 0..scans {
        let scan = simulate_scan(&w, &Pose2::IDENTITY, &model, &[], &mut rng);
        let truth = simulate_scan(&w, &Pose2::IDENTITY, &model.noiseless(), &[], &mut rng);
        for (r, t) in scan.ranges_m().iter().zip(truth.ranges_m()) {
            if r.is_finite() {
                errors.push(r - t);
            }
        }
    }
    let n = errors.len() as f64;
    let mean = errors.iter().sum::<f64>() / n;
    (errors.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
}

#[test]
fn noise_matches_the_data_sheet() {
    let near = range_std(5.0, 10);
    let far = range_std(15.0, 10);
    assert!((near - 0.010).abs() < 0.2 * 0.010, "σ at 5 m = {near}");
    assert!((far - 0.017).abs() < 0.2 * 0.017, "σ at 15 m = {far}");
}

/// Ranges as bit patterns, so that `NaN` (no return) compares equal to itself.
fn range_bits(scan: &lidarmap::scan::Scan) -> Vec<u64> {
    scan.ranges_m().iter().map(|r| r.to_bits()).collect()
}

#[test]
fn same_seed_same_scan() {
    let s = WorldKind::Office.scenario();
    let people = random_people(&s.world, 3, 0.25, &mut rng());
    assert_eq!(people, random_people(&s.world, 3, 0.25, &mut rng()));
    let model = SensorModel::utm30lx();
    let pose = s.sensors[0].1;
    let a = simulate_scan(&s.world, &pose, &model, &people, &mut rng());
    let b = simulate_scan(&s.world, &pose, &model, &people, &mut rng());
    assert_eq!(range_bits(&a), range_bits(&b));
    assert_eq!(a.bearings_rad(), b.bearings_rad());
    let mut other = ChaCha8Rng::seed_from_u64(SEED + 1);
    let c = simulate_scan(&s.world, &pose, &model, &people, &mut other);
    assert_ne!(range_bits(&a), range_bits(&c));
    // Dropouts happen at about the configured rate (0.2 %) where every beam has a wall in range.
    let beams = 50 * model.beams;
    let dropped: usize = (0..50)
        .map(|_| {
            let scan = simulate_scan(
                &box_world(),
                &Pose2::new(5.0, 3.5, 0.0),
                &model,
                &[],
                &mut other,
            );
            scan.len() - scan.valid_count()
        })
        .sum();
    let rate = dropped as f64 / beams as f64;
    assert!((0.001..0.003).contains(&rate), "dropout rate {rate}");
}

#[test]
fn sick_model_shape() {
    let m = SensorModel::sick_lms();
    let scan = simulate_scan(
        &box_world(),
        &Pose2::new(5.0, 0.5, FRAC_PI_2),
        &m,
        &[],
        &mut rng(),
    );
    assert_eq!(scan.len(), 181);
    assert!((scan.fov_rad() - PI).abs() < EPS);
    assert!(scan.valid_count() > 170);
    assert!(SensorModel::utm30lx().validate().is_ok());
    let bad = SensorModel {
        beams: 0,
        ..SensorModel::utm30lx()
    };
    assert!(bad.validate().is_err());
}

#[test]
fn pgm_plain_and_binary() {
    let p2 = b"P2\n# a comment\n3 2\n# another\n255\n0 128 255\n 10 20\n30\n";
    let img = parse_pgm(p2).unwrap();
    assert_eq!((img.width, img.height, img.max_value), (3, 2, 255));
    assert_eq!(img.pixels, vec![0, 128, 255, 10, 20, 30]);
    let mut p5 = b"P5 # comment after magic\n2 2\n255\n".to_vec();
    p5.extend([0u8, 254, 205, 255]);
    assert_eq!(parse_pgm(&p5).unwrap().pixels, vec![0, 254, 205, 255]);
    let mut p5_16 = b"P5\n2 1\n65535\n".to_vec();
    p5_16.extend([0x12, 0x34, 0xff, 0xff]);
    let img = parse_pgm(&p5_16).unwrap();
    assert_eq!(
        (img.max_value, img.pixels.clone()),
        (65535, vec![0x1234, 0xffff])
    );
}

/// Found by fuzzing (`fuzz/run`, target occupancy): a plain PGM header promising 300 000 × 999
/// samples in a 15-byte file reserved 600 MB before reading any. Memory is now reserved for no
/// more samples than the bytes left can hold; a header whose size cannot be reserved at all is
/// the same truncation error.
#[test]
fn a_plain_pgm_header_promising_more_than_the_file_holds_is_truncated() {
    // The minimised fuzz input after its NUL (the YAML before it is empty): width 300000
    // straight after the magic, height 999, maxval 9, one sample.
    assert_eq!(
        parse_pgm(b"P2300000\n999\n9"),
        Err(PgmError::Truncated {
            expected: 299_700_000,
            found: 0
        })
    );
    assert_eq!(
        parse_pgm(b"P2 4000000000 4000000000 9 1 2"),
        Err(PgmError::Truncated {
            expected: 16_000_000_000_000_000_000,
            found: 2
        })
    );
}

#[test]
fn pgm_errors() {
    assert!(matches!(
        parse_pgm(b"P6\n1 1\n255\n\0\0\0"),
        Err(PgmError::BadMagic { .. })
    ));
    assert!(matches!(parse_pgm(b""), Err(PgmError::BadMagic { .. })));
    let mut short = b"P5\n4 4\n255\n".to_vec();
    short.extend([0u8; 10]);
    assert_eq!(
        parse_pgm(&short),
        Err(PgmError::Truncated {
            expected: 16,
            found: 10
        })
    );
    assert_eq!(
        parse_pgm(b"P2 2 2 255 1 2 3"),
        Err(PgmError::Truncated {
            expected: 4,
            found: 3
        })
    );
    assert!(matches!(
        parse_pgm(b"P2 2 1 255 1 300"),
        Err(PgmError::BadSample { index: 1, .. })
    ));
    assert!(matches!(
        parse_pgm(b"P5\nx 2\n255\n"),
        Err(PgmError::BadHeader { field: "width", .. })
    ));
    let msg = PgmError::Truncated {
        expected: 16,
        found: 10,
    }
    .to_string();
    assert!(msg.contains("truncated"), "{msg}");
}

/// A temporary folder for map files, unique per test.
fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("lidarmap-sim-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn map_server_yaml_and_semantics() {
    let dir = temp_dir("yaml");
    // 3 × 2: top row occupied / free / unknown, bottom row free; origin (−1, 2).
    std::fs::write(dir.join("m.pgm"), b"P2\n3 2\n255\n0 254 205\n255 255 255\n").unwrap();
    let yaml = "# a map\nimage: m.pgm\nresolution: 0.5\norigin: [-1.0, 2.0, 0.0]\nnegate: 0\n\
                occupied_thresh: 0.65\nfree_thresh: 0.196\n";
    std::fs::write(dir.join("m.yaml"), yaml).unwrap();
    let world = World::from_map_server(dir.join("m.yaml")).unwrap();
    let g = world.grid().unwrap();
    assert_eq!((g.width(), g.height()), (3, 2));
    assert_eq!(g.cell(0, 0), Cell::Occupied);
    assert_eq!(g.cell(1, 0), Cell::Free);
    assert_eq!(g.cell(2, 0), Cell::Unknown);
    // Centre of (col 0, row 0) = origin + (0.5·0.5, (2 − 0 − 0.5)·0.5) = (−0.75, 2.75).
    assert!((g.cell_center(0, 0) - Point::new(-0.75, 2.75)).norm() < EPS);
    let (min, max) = world.bounds();
    assert!(
        (min - Point::new(-1.0, 2.0)).norm() < EPS && (max - Point::new(0.5, 3.0)).norm() < EPS
    );
    // negate: 1 flips black and white.
    std::fs::write(dir.join("n.yaml"), yaml.replace("negate: 0", "negate: 1")).unwrap();
    let negated = World::from_map_server(dir.join("n.yaml")).unwrap();
    assert_eq!(negated.grid().unwrap().cell(0, 0), Cell::Free);
    assert_eq!(negated.grid().unwrap().cell(0, 1), Cell::Occupied);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn map_server_errors_name_file_and_line() {
    let dir = temp_dir("errors");
    let bad = dir.join("bad.yaml");
    std::fs::write(&bad, "image: m.pgm\nresolution: 0.o5\n").unwrap();
    let msg = World::from_map_server(&bad).unwrap_err().to_string();
    assert!(
        msg.contains("bad.yaml:2") && msg.contains("bad number"),
        "{msg}"
    );
    std::fs::write(
        &bad,
        "image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nfree_thresh: 0.1\n",
    )
    .unwrap();
    let msg = World::from_map_server(&bad).unwrap_err().to_string();
    assert!(
        msg.contains("bad.yaml") && msg.contains("occupied_thresh"),
        "{msg}"
    );
    let yaml = "image: gone.pgm\nresolution: 0.05\norigin: [0, 0, 0]\noccupied_thresh: 0.65\nfree_thresh: 0.2\n";
    std::fs::write(&bad, yaml).unwrap();
    let msg = World::from_map_server(&bad).unwrap_err().to_string();
    assert!(msg.contains("gone.pgm"), "{msg}");
    std::fs::write(dir.join("gone.pgm"), b"P5\n4 4\n255\n\0\0").unwrap();
    let msg = World::from_map_server(&bad).unwrap_err().to_string();
    assert!(
        msg.contains("gone.pgm") && msg.contains("truncated"),
        "{msg}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// Checks a placed sensor: free, near a wall, and its scan has ≥ 30 % returns.
fn check_placement(world: &World, pose: &Pose2, rng: &mut ChaCha8Rng) -> f64 {
    let p = Point::new(pose.x, pose.y);
    assert!(world.is_free(&p, 0.05), "{pose:?} not free");
    // An occupied cell's distance is to its square, so the placement's 0.3 m bound holds exactly.
    let d = world.obstacle_distance(&p, 1.0);
    assert!(
        d.is_some_and(|d| d <= 0.3 + EPS),
        "{pose:?} is {d:?} from a wall"
    );
    let scan = simulate_scan(world, pose, &SensorModel::utm30lx(), &[], rng);
    let valid = scan.valid_count() as f64 / scan.len() as f64;
    assert!(valid >= 0.3, "{pose:?} sees only {valid}");
    valid
}

#[test]
fn placement_in_vector_worlds() {
    let mut rng = rng();
    let params = PlacementParams::default();
    for kind in WorldKind::all() {
        let s = kind.scenario();
        for _ in 0..5 {
            let pose = place_wall_sensor(&s.world, &mut rng, &params)
                .unwrap_or_else(|| panic!("{kind}: no placement"));
            check_placement(&s.world, &pose, &mut rng);
            // Inside: within the walls' bounding box.
            let (min, max) = s.world.bounds();
            assert!(pose.x > min.x && pose.y > min.y && pose.x < max.x && pose.y < max.y);
        }
    }
    assert_eq!(place_wall_sensor(&World::new(), &mut rng, &params), None);
    let inverted = PlacementParams {
        min_wall_offset_m: 0.5,
        ..PlacementParams::default()
    };
    assert!(inverted.validate().is_err());
    assert!(params.validate().is_ok());
}

#[test]
fn placement_in_a_grid_world() {
    // A 4 × 3 m room of 5 cm cells, walls one cell thick, unknown outside.
    let (w, h) = (90, 70);
    let cells = (0..w * h)
        .map(|k| {
            let (c, r) = (k % w, k / w);
            let ring = |a: usize, lo: usize, hi: usize| a == lo || a == hi;
            if c < 5 || r < 5 || c > 84 || r > 64 {
                Cell::Unknown
            } else if ring(c, 5, 84) || ring(r, 5, 64) {
                Cell::Occupied
            } else {
                Cell::Free
            }
        })
        .collect();
    let world = World::from_grid(OccupancyGrid::new(w, h, 0.05, Pose2::IDENTITY, cells).unwrap());
    let mut rng = rng();
    for _ in 0..5 {
        let pose = place_wall_sensor(&world, &mut rng, &PlacementParams::default()).unwrap();
        check_placement(&world, &pose, &mut rng);
        let (min, max) = (Point::new(0.3, 0.3), Point::new(4.2, 3.2));
        assert!(
            pose.x > min.x && pose.y > min.y && pose.x < max.x && pose.y < max.y,
            "{pose:?}"
        );
    }
}

#[test]
fn people_are_in_free_space_and_change_per_scan() {
    let s = WorldKind::Office.scenario();
    let sensors = s.sensors.iter().map(|(_, p)| Point::new(p.x, p.y));
    let crowd = People::new(5, 0.25).keeping_away_from(sensors, 0.5);
    let mut rng = rng();
    let a = crowd.sample(&s.world, &mut rng);
    let b = crowd.sample(&s.world, &mut rng);
    assert_eq!(a.len(), 5);
    assert_ne!(a, b);
    let (min, max) = s.world.bounds();
    for c in a.iter().chain(&b) {
        assert!(s.world.is_free(&c.center, c.radius_m));
        assert!(
            c.center.x > min.x && c.center.y > min.y && c.center.x < max.x && c.center.y < max.y
        );
        for (_, p) in &s.sensors {
            assert!((Point::new(p.x, p.y) - c.center).norm() >= 0.75 - EPS);
        }
    }
    // People occlude: some beams of a scan with people are shorter than without.
    let model = SensorModel::utm30lx().noiseless();
    let pose = s.sensors[0].1;
    let empty = simulate_scan(&s.world, &pose, &model, &[], &mut rng);
    let crowded = simulate_scan(&s.world, &pose, &model, &a, &mut rng);
    assert_ne!(empty, crowded);
}

#[test]
fn bundled_worlds_are_seen_by_their_sensors() {
    let model = SensorModel::utm30lx();
    let mut rng = rng();
    for kind in WorldKind::all() {
        let s = kind.scenario();
        assert_eq!(s.name, kind.to_string());
        assert_eq!(kind.to_string().parse::<WorldKind>().unwrap(), kind);
        for (name, pose) in &s.sensors {
            let p = Point::new(pose.x, pose.y);
            assert!(s.world.is_free(&p, 0.05), "{kind}/{name} not free");
            let scan = simulate_scan(&s.world, pose, &model, &[], &mut rng);
            let valid = scan.valid_count() as f64 / scan.len() as f64;
            assert!(valid > 0.5, "{kind}/{name}: {valid:.2} valid");
        }
    }
    let expected = [3, 3, 3, 4, 8];
    let counts = WorldKind::all().map(|k| k.scenario().sensors.len());
    assert_eq!(counts, expected);
    assert!("hall"
        .parse::<WorldKind>()
        .unwrap_err()
        .to_string()
        .contains("l-corridor"));
}

#[test]
fn symmetric_corridor_is_periodic() {
    let s = WorldKind::SymmetricCorridor.scenario();
    // With a 12 m range, neither position sees the open ends: the scans must agree exactly.
    let model = SensorModel {
        max_range_m: 12.0,
        ..SensorModel::utm30lx().noiseless()
    };
    for x in [14.0, 15.3, 17.9] {
        for (y, theta) in [(0.15, FRAC_PI_2), (1.25, 0.3), (2.3, -2.0)] {
            let a = simulate_scan(&s.world, &Pose2::new(x, y, theta), &model, &[], &mut rng());
            let b = simulate_scan(
                &s.world,
                &Pose2::new(x + 4.0, y, theta),
                &model,
                &[],
                &mut rng(),
            );
            assert_eq!(a.valid_count(), b.valid_count());
            for (ra, rb) in a.ranges_m().iter().zip(b.ranges_m()) {
                assert!(
                    ra.is_nan() && rb.is_nan() || (ra - rb).abs() < EPS,
                    "{ra} vs {rb}"
                );
            }
        }
    }
    // Shifting by 2 m (half a period) changes the scan.
    let pose = Pose2::new(15.0, 0.15, FRAC_PI_2);
    let a = simulate_scan(&s.world, &pose, &model, &[], &mut rng());
    let b = simulate_scan(
        &s.world,
        &Pose2 { x: 17.0, ..pose },
        &model,
        &[],
        &mut rng(),
    );
    let differ = a
        .ranges_m()
        .iter()
        .zip(b.ranges_m())
        .filter(|(x, y)| (*x - *y).abs() > 0.01)
        .count();
    assert!(differ > 50, "{differ} beams differ");
}

/// Neighbouring Floor sensors share at least this fraction of their returns, and no pair more
/// than the maximum.
const MIN_NEIGHBOUR_OVERLAP: f64 = 0.2;
const MAX_NEIGHBOUR_OVERLAP: f64 = 0.7;

#[test]
fn floor_sensors_overlap_as_neighbours() {
    let s = WorldKind::Floor.scenario();
    let model = SensorModel::utm30lx().noiseless();
    let scans: Vec<_> = s
        .sensors
        .iter()
        .map(|(_, pose)| simulate_scan(&s.world, pose, &model, &[], &mut rng()))
        .collect();
    let n = s.sensors.len();
    let (poses, names): (Vec<_>, Vec<_>) = s.sensors.iter().map(|(name, p)| (*p, name)).unzip();
    let one_way =
        |i: usize, j: usize| scan_overlap(&s.world, &poses[i], &scans[i], &poses[j], &model);
    // Symmetric overlap: the mean of both directions.
    let overlap = |i: usize, j: usize| (one_way(i, j) + one_way(j, i)) / 2.0;
    let mut reached = vec![false; n];
    let mut stack = vec![0];
    reached[0] = true;
    while let Some(i) = stack.pop() {
        for (j, seen) in reached.iter_mut().enumerate().filter(|(j, _)| *j != i) {
            let o = overlap(i, j);
            let (a, b) = (names[i], names[j]);
            assert!(o <= MAX_NEIGHBOUR_OVERLAP, "{a} and {b} overlap {o:.2}");
            if o >= MIN_NEIGHBOUR_OVERLAP && !*seen {
                *seen = true;
                stack.push(j);
            }
        }
    }
    let lonely: Vec<_> = (0..n).filter(|&i| !reached[i]).map(|i| names[i]).collect();
    assert!(
        lonely.is_empty(),
        "not connected by ≥ 20 % overlaps: {lonely:?}"
    );
}

/// A real map_server map: folder, YAML, image override (the GDC YAMLs name `2.pgm` / `3.pgm`,
/// renamed in our copy), and the size SOURCE.md gives [m].
struct RealMap {
    folder: &'static str,
    yaml: &'static str,
    image: Option<&'static str>,
    size_m: (f64, f64),
}

const REAL_MAPS: [RealMap; 7] = [
    RealMap {
        folder: "map-intel-lab",
        yaml: "intel.metric.yaml",
        image: None,
        size_m: (28.95, 29.05),
    },
    RealMap {
        folder: "map-willow-garage",
        yaml: "willow-full.yaml",
        image: None,
        size_m: (54.0, 58.7),
    },
    RealMap {
        folder: "map-utexas-gdc",
        yaml: "gdc_floor2.yaml",
        image: Some("gdc_floor2.pgm"),
        size_m: (90.0, 70.0),
    },
    RealMap {
        folder: "map-utexas-gdc",
        yaml: "gdc_floor3.yaml",
        image: Some("gdc_floor3.pgm"),
        size_m: (92.9, 62.8),
    },
    RealMap {
        folder: "map-yujin-office",
        yaml: "yujin_rnd_hokuyo.yaml",
        image: None,
        size_m: (36.6, 19.5),
    },
    RealMap {
        folder: "map-yujin-office",
        yaml: "yujin_inno_room.yaml",
        image: None,
        size_m: (9.2, 9.65),
    },
    RealMap {
        folder: "map-yujin-office",
        yaml: "6th_floor_plan.yaml",
        image: None,
        size_m: (60.1, 19.8),
    },
];

/// Map size tolerance: SOURCE.md rounds to 0.1 m [m].
const MAP_SIZE_TOL_M: f64 = 0.06;

#[test]
fn real_maps_load_place_and_scan() {
    let Some(data) = data_dir() else { return };
    let mut rng = rng();
    let params = PlacementParams {
        min_valid_fraction: 0.35,
        ..PlacementParams::default()
    };
    for map in &REAL_MAPS {
        let yaml = data.join(map.folder).join(map.yaml);
        let mut meta = MapMetadata::read(&yaml).unwrap();
        if let Some(image) = map.image {
            meta.image = data.join(map.folder).join(image);
        }
        let grid = OccupancyGrid::load(&meta).unwrap_or_else(|e| panic!("{e}"));
        let (w_m, h_m) = (
            grid.width() as f64 * grid.resolution_m(),
            grid.height() as f64 * grid.resolution_m(),
        );
        assert!(
            (w_m - map.size_m.0).abs() < MAP_SIZE_TOL_M
                && (h_m - map.size_m.1).abs() < MAP_SIZE_TOL_M,
            "{}: {w_m} × {h_m} m",
            map.yaml
        );
        let world = World::from_grid(grid);
        for _ in 0..2 {
            let pose = place_wall_sensor(&world, &mut rng, &params)
                .unwrap_or_else(|| panic!("{}: no placement", map.yaml));
            let valid = check_placement(&world, &pose, &mut rng);
            assert!(valid > 0.3, "{}: {valid}", map.yaml);
        }
    }
}

#[test]
fn real_map_yaml_without_metric_fix_is_twice_as_large() {
    let Some(data) = data_dir() else { return };
    let world = World::from_map_server(data.join("map-intel-lab/intel.yaml")).unwrap();
    let (min, max) = world.bounds();
    assert!((max.x - min.x - 57.9).abs() < 1e-6, "{min} {max}");
    // The GDC YAMLs name images that are not in our copy: the error names the missing file.
    let err = World::from_map_server(data.join("map-utexas-gdc/gdc_floor2.yaml")).unwrap_err();
    assert!(err.to_string().contains("2.pgm"), "{err}");
}

#[test]
fn a_tilted_sensor_sees_less_of_another_view_the_steeper_it_looks_down() {
    use lidarmap::scan::{Mount, View};
    use lidarmap::sim::mounted_scan_overlap;
    let world = box_world();
    let model = SensorModel::utm30lx().noiseless();
    let a = Pose2::new(0.15, 3.5, 0.0);
    let b = Pose2::new(9.85, 3.2, std::f64::consts::PI);
    let scan_a = simulate_scan(&world, &a, &model, &[], &mut rng());
    let level = scan_overlap(&world, &a, &scan_a, &b, &model);
    let view_a = View::level(&scan_a);
    let same = mounted_scan_overlap(&world, &a, &view_a, &b, &Mount::LEVEL, &model, 0.08);
    assert!(level > 0.5, "{level}");
    assert_eq!(same, level);
    let pitched = |pitch_deg: f64| {
        let mount = Mount {
            height_m: Some(1.0),
            pitch_rad: pitch_deg.to_radians(),
        };
        mounted_scan_overlap(&world, &a, &view_a, &b, &mount, &model, 0.08)
    };
    // At 1 m and 5°, B's beams meet the floor 1 / tan 5° = 11.4 m ahead: beyond the 10 m box.
    assert_eq!(pitched(5.0), level);
    // At 10°, 20°, 30°: 5.7 m, 2.7 m, 1.7 m.
    let mut last = level;
    for pitch_deg in [10.0, 20.0, 30.0] {
        let o = pitched(pitch_deg);
        assert!(o < last, "pitch {pitch_deg}°: {o} ≥ {last}");
        assert!(
            o > 0.0,
            "pitch {pitch_deg}°: B still sees the walls beside it"
        );
        last = o;
    }
}
