//! One registered pair as SVG, to see why it came out as it did.
//!
//! Input: both prepared scans and the [`Registration`]. Output: the map picture ([`map_svg_with`])
//! of the two sensors in A's frame, B at its pose, with
//! - every point that lies in the other sensor's free space at that pose ringed (the evidence
//!   against the pose, §3.5);
//! - the alternatives as dashed crosses in B's colour, labelled with their rank and support.
//!
//! For `no_match` B is drawn at the strongest rejected candidate (the first alternative), so the
//! picture shows what was in the way; with no candidate at all B is listed as not placed.

use super::map_svg::{map_svg_with, Overlay};
use crate::geometry::{Point, Pose2};
use crate::map::{MergedMap, Placement, SensorCloud};
use crate::register::{
    point_verdicts, ConsistencyParams, PreparedScan, Registration, Status, Verdict,
};

/// The picture of `result` (see the module docs); `names` are A's and B's files, for the legend.
pub fn pair_svg(
    a: &PreparedScan,
    b: &PreparedScan,
    result: &Registration,
    names: [&str; 2],
    params: &ConsistencyParams,
) -> String {
    // Where B is drawn, and which alternatives are drawn as ghosts.
    let (pose, ghosts_from) = match result.a_from_b {
        Some(p) => (Some(p), 0),
        None => (result.alternatives.first().map(|alt| alt.a_from_b), 1),
    };
    let placement = |name: &str, pose: Option<Pose2>| Placement {
        name: name.to_string(),
        world_from_sensor: pose,
        height_m: None,
        pitch_rad: 0.0,
        covariance: [[0.0; 3]; 3],
        note: None,
    };
    let cloud = |sensor: usize, scan: &PreparedScan, pose: &Pose2| SensorCloud {
        sensor,
        world_from_sensor: *pose,
        origin_z_m: 0.0,
        hits_world: scan
            .view
            .points
            .iter()
            .map(|p| pose.transform_point(p))
            .collect(),
        hits_z_m: vec![0.0; scan.view.points.len()],
    };
    let mut map = MergedMap {
        placements: vec![
            placement(&format!("A: {}", names[0]), Some(Pose2::IDENTITY)),
            placement(&format!("B: {}", names[1]), pose),
        ],
        clouds: vec![cloud(0, a, &Pose2::IDENTITY)],
    };
    let mut overlay = Overlay {
        rings_label: "in the other sensor's free space".to_string(),
        ..Overlay::default()
    };
    if let Some(pose) = pose {
        map.clouds.push(cloud(1, b, &pose));
        let (b_in_a, a_in_b) = point_verdicts(a, b, &pose, params);
        let violating = |verdicts: &[Verdict], cloud: &SensorCloud| -> Vec<Point> {
            verdicts
                .iter()
                .zip(&cloud.hits_world)
                .filter(|(v, _)| **v == Verdict::Violates)
                .map(|(_, p)| *p)
                .collect()
        };
        overlay.rings = violating(&a_in_b, &map.clouds[0]);
        overlay.rings.extend(violating(&b_in_a, &map.clouds[1]));
    }
    overlay.ghosts = result
        .alternatives
        .iter()
        .enumerate()
        .skip(ghosts_from)
        .map(|(k, alt)| {
            let label = format!("B? {} ({:.2})", k + 1, alt.score);
            (1, alt.a_from_b, label)
        })
        .collect();
    map_svg_with(&map, &title(result, pose.as_ref()), &overlay)
}

/// "matched: B at (x, y, θ) in A's frame, support s, violations v".
fn title(result: &Registration, pose: Option<&Pose2>) -> String {
    let at = |p: &Pose2| format!("({:.3} m, {:.3} m, {:.2}°)", p.x, p.y, p.theta.to_degrees());
    match (result.status, pose) {
        (Status::NoMatch, Some(p)) => format!(
            "no_match: B drawn at the strongest rejected candidate {} in A's frame",
            at(p)
        ),
        (Status::NoMatch, None) => "no_match: no candidate for B".to_string(),
        (status, Some(p)) => format!(
            "{status}: B at {} in A's frame, support {:.3}, violations {:.3}",
            at(p),
            result.score,
            result.violation_ratio
        ),
        (status, None) => format!("{status}: B not placed"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::register::test_pairs::office_pair;
    use crate::register::{register, RegisterParams};

    #[test]
    fn a_wrong_pose_is_ringed_where_the_right_one_is_not() {
        let (a, b, truth) = office_pair();
        let params = RegisterParams::default();
        let result = register(&a, &b, &params).unwrap();
        assert_eq!(result.status, Status::Matched);
        let names = ["a.csv", "b<1>.csv"];
        let right = pair_svg(&a, &b, &result, names, &params.consistency);
        assert!(right.contains("matched: B at ("), "{}", &right[..400]);
        assert!(right.contains("B: b&lt;1&gt;.csv"));
        // Both sensors are drawn, B at the answer.
        assert_eq!(right.matches(r#"class="sensor""#).count(), 2);
        // The same result with B turned a quarter about its own position.
        let wrong = Registration {
            a_from_b: Some(truth * Pose2::new(0.0, 0.0, std::f64::consts::FRAC_PI_2)),
            ..result.clone()
        };
        let wrong = pair_svg(&a, &b, &wrong, names, &params.consistency);
        let rings = |svg: &str| -> usize {
            svg.split(r#"class="rings" d=""#)
                .nth(1)
                .map_or(0, |d| d.split('"').next().unwrap().matches('M').count())
        };
        assert!(
            rings(&wrong) > 10 * rings(&right).max(1),
            "{} vs {}",
            rings(&wrong),
            rings(&right)
        );
        assert!(wrong.contains("in the other sensor&apos;s free space ("));
    }

    #[test]
    fn no_match_draws_b_at_its_strongest_rejected_candidate() {
        let (a, b, truth) = office_pair();
        let params = RegisterParams::default();
        let mut result = register(&a, &b, &params).unwrap();
        let candidate = truth * Pose2::new(0.5, 0.0, 0.0);
        result.status = Status::NoMatch;
        result.a_from_b = None;
        result.alternatives.insert(
            0,
            crate::register::Alternative {
                a_from_b: candidate,
                score: 0.1,
                overlap: 0.2,
                violation_ratio: 0.3,
            },
        );
        let svg = pair_svg(&a, &b, &result, ["a", "b"], &params.consistency);
        assert!(svg.contains("no_match: B drawn at the strongest rejected candidate ("));
        assert_eq!(svg.matches(r#"class="sensor""#).count(), 2);
        // The drawn candidate is not a ghost as well.
        assert_eq!(
            svg.matches(r#"class="ghost""#).count(),
            result.alternatives.len() - 1
        );
        result.alternatives.clear();
        let svg = pair_svg(&a, &b, &result, ["a", "b"], &params.consistency);
        assert!(svg.contains("no_match: no candidate for B"));
        assert!(svg.contains("not placed"));
    }
}
