//! The configuration file the CLI loads: [`RegisterParams`] as TOML, every parameter commented.
//!
//! The file's layout is exactly the serde layout of [`RegisterParams`]: one table per stage
//! (`[projection]`, `[features.grouping]`, `[features.segments]`, `[features.edges]`,
//! `[hypotheses]`, `[score]`, `[consistency]`, `[refine]`, `[decision]`). Every key is optional
//! (a missing one keeps its default); an unknown key is an error, so a typo cannot silently fall
//! back to a default.
//!
//! [`defaults_toml`] serialises `RegisterParams::default()` and puts a `# meaning [unit]` line
//! above each key and a `# stage (§)` line above each table, all taken from [`COMMENTS`], the one
//! table of comments. A unit test keeps that table and the structs in step.
//!
//! Errors name the file and, for a syntax or schema error, the line: `{path}:{line}: {reason}`.

use crate::register::RegisterParams;
use crate::ParamError;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Why a configuration file could not be used.
#[derive(Debug, Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{}: {source}", .path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// The text is not valid TOML or does not fit [`RegisterParams`] (an unknown key, a wrong
    /// type).
    #[error("{}:{line}: {reason}", .path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line of the problem.
        line: usize,
        /// What is wrong, as the TOML parser says it.
        reason: String,
    },
    /// A value is outside its valid range.
    #[error("{}: {source}", .path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// Which parameter and why.
        source: ParamError,
    },
}

/// Every table and key of the configuration with its comment: tables name the method stage,
/// keys give meaning and unit (from the fields' doc comments).
pub const COMMENTS: &[(&str, &str)] = &[
    ("projection", "Beams → points in the horizontal plane (eq. 1, eq. 16; §4.1)."),
    ("projection.floor_margin_m", "Hits lower than this above the floor are floor, dropped when the height is known [m]."),
    ("features", "Feature extraction (§3.3)."),
    ("features.grouping", "Grouping of neighbouring points (§3.3.1)."),
    ("features.grouping.t_pdist_m", "Smallest jump that splits a group, T_pdist [m]. Larger: fewer, bigger groups."),
    ("features.grouping.t_pdist_max_m", "Largest jump threshold, however far the points [m]."),
    ("features.grouping.spacing_factor", "Jump allowance in beam spacings, k [-]: the threshold grows as k·r·Δφ."),
    ("features.grouping.min_points", "Fewest points in a kept group [-]."),
    ("features.grouping.min_density_per_m", "Lowest density of a kept group, points per metre of its path [1/m]."),
    ("features.segments", "Line segments: Hough/RANSAC hybrid, merging, length filter (§3.3.2)."),
    ("features.segments.t_lp_m", "Largest point-to-line distance while growing a segment, T_lp [m]. Larger: fewer, longer, looser segments."),
    ("features.segments.t_angle_deg", "Largest direction difference of two segments that merge, T_angle [deg]."),
    ("features.segments.t_ed_m", "Largest distance between the nearest ends of two segments that merge, T_ed [m]."),
    ("features.segments.t_merge_offset_m", "Largest offset of one merging segment's ends from the other's line [m]."),
    ("features.segments.t_len_m", "Shortest segment kept, T_len [m]."),
    ("features.segments.min_points", "Fewest points in a segment [-]."),
    ("features.segments.sweep_step_deg", "Angular step of the line sweep through a seed point (eq. 2) [deg]."),
    ("features.edges", "Edge points: corners, spikes and group ends (§3.3.3)."),
    ("features.edges.t_phi_deg", "Largest angle at a point that makes it an edge point, T_phi [deg]. Larger: more, weaker corners."),
    ("features.edges.support_m", "Distance to the neighbours that define the angle at a point [m]."),
    ("features.edges.shadow_margin_m", "A group end is shadowed when the next beam returns this much nearer [m]."),
    ("hypotheses", "Hypotheses from line pairs and edge-point pairs, by voting (§3.4.1–§3.4.2)."),
    ("hypotheses.rotation_bin_deg", "Bin width of the rotation histogram [deg]."),
    ("hypotheses.max_rotations", "Most rotations tried [-]."),
    ("hypotheses.min_rotation_share", "A rotation peak is tried when it has at least this share of the strongest one's votes [-]."),
    ("hypotheses.sweep_below_support_m", "Below this much matched segment length the rotation is also swept over [0, 2π) [m]."),
    ("hypotheses.alpha_step_deg", "Step of that sweep, the paper's α (§3.4.2) [deg]."),
    ("hypotheses.rotation_neighbours", "Rotations tried either side of each histogram peak, a bin apart [-]."),
    ("hypotheses.pair_angle_tol_deg", "Largest direction difference of a segment pair that votes under a rotation [deg]."),
    ("hypotheses.t_overlap_m", "Least shared length of a sliding line pair, T_overlap (eq. 9) [m]."),
    ("hypotheses.translation_cell_m", "Cell size of the translation grid [m]. Smaller: sharper but sparser peaks."),
    ("hypotheses.peaks_per_rotation", "Hypotheses kept per rotation [-]."),
    ("hypotheses.min_votes", "Fewest votes for a hypothesis [-]."),
    ("score", "The MATCH score, MATCH = β·SIM + (1−β)·CON (eq. 8–14; §3.4.3)."),
    ("score.beta", "Weight of SIM against CON, β (eq. 14) [-]."),
    ("score.t_dist_m", "Largest LineDistance of two segments on one surface, T_dist (eq. 9) [m]."),
    ("score.t_overlap_m", "Least shared length of two segments on one surface, T_overlap (eq. 9) [m]."),
    ("score.t_angle_deg", "Largest direction difference of two segments on one surface [deg] (a pre-filter; eq. 9 bounds it through T_dist)."),
    ("score.t_epd_m", "Largest distance of two edge points that agree, T_epd (eq. 13) [m]; at most 0.5 m."),
    ("consistency", "Agreement, overlap and the free-space test (§3.5)."),
    ("consistency.agree_tol_m", "Largest point-to-surface distance of a point that agrees, for a refined pose [m]."),
    ("consistency.coarse_agree_tol_m", "The same for an unrefined hypothesis, whose pose may be off by a cell or a degree [m]."),
    (
        "consistency.free_margin_m",
        "A point violates free space when the other sensor saw the disk of this radius around it as empty, for a refined pose [m].",
    ),
    ("consistency.coarse_free_margin_m", "The same for an unrefined hypothesis [m]."),
        (
        "consistency.free_margin_per_m",
        "…plus this much per metre of range, for angular error and beam width [m/m].",
    ),
    ("consistency.max_violation_ratio", "Largest share of visible points in the other's free space, for a refined pose [-]."),
    ("consistency.coarse_max_violation_ratio", "The same for an unrefined hypothesis [-]."),
    ("consistency.tilted_max_wall_violation_m", "For a pair with a tilted sensor, the most wall surface (groups at least wall_min_extent_m long end to end) the two scans may put in each other's free space at a refined pose, both directions together [m]. A tilted sensor's free space ends where its beams meet the floor, so a wrong pose contradicts it on a few decimetres at most, well within max_violation_ratio; but what it contradicts there is wall, which no passer-by explains. Assumes walls stand from the floor to above both scan planes: raise it where furniture of limited height sits in both views (1e6: off)."),
    ("consistency.wall_min_extent_m", "A group at least this long end to end counts as wall, not a passer-by [m]."),
    ("consistency.coarse_points", "Points tested per scan for an unrefined hypothesis (evenly subsampled) [-]."),
    ("refine", "Local refinement: robust symmetric point-to-line ICP and the pose covariance."),
    ("refine.max_iterations", "Most Gauss–Newton iterations [-]."),
    ("refine.initial_gate_m", "Correspondence gate at the first iteration [m]: the largest start error it can fix."),
    ("refine.final_gate_m", "Correspondence gate it shrinks to [m]."),
    ("refine.robust_scale_m", "Scale c of the Cauchy loss [m]. Smaller: more robust, slower to converge."),
    ("refine.max_points", "Points used per scan (evenly subsampled) [-]."),
    ("refine.converged_m", "Stop when a step moves less than this [m] …"),
    ("refine.converged_deg", "… and turns less than this [deg]."),
    ("decision", "Confidence: shortlist, refinement and the judgement against the best distinct alternative."),
    ("decision.scored", "Hypotheses tested for consistency, strongest votes first [-]."),
    (
        "decision.rescued",
        "Of those, the strongest this many that fail the coarse test, each with at least 60 % of the strongest one's votes, are aligned briefly (a few ICP steps) and tested again: a vote peak can sit half a metre from the pose it stands for [-].",
    ),
    (
        "decision.full_rotations",
        "Every hypothesis at the strongest this many rotations (ranked by their strongest hypothesis) is tested as well, however few votes it has: at the right rotation the true translation's peak can rank in the middle of that rotation's peaks, behind crossings of unrelated parallel walls [-]. 0: by votes only; 36, the default, every rotation the histogram gives (max_rotations peaks with rotation_neighbours either side). Not for a pair with a tilted sensor: seeing only the walls near it (its farther beams end on the floor), it fits elsewhere by chance too often.",
    ),
    (
        "decision.full_rotation_min_evidence",
        "A pose only that search found (no candidate from the `scored` strongest refined to it) counts, as the answer or as an alternative, only when its evidence (surface agreeing minus 10x surface in the other's free space) is at least this share of both scans' surface: the more poses tested, the likelier one fits by chance [-].",
    ),
    (
        "decision.segment_backed_min_evidence",
        "... or at least this share, when the two scans' segments also agree there (the paper's MATCH, eq. 14, at least segment_backed_min_match): at 20-30 % overlap a true pose only the full rotations find can have no more than a quarter of the surface agreeing, and the chance fits with as little are mostly clutter agreeing without one wall segment on another [-].",
    ),
    (
        "decision.segment_backed_min_match",
        "The MATCH that backs such a pose (about one segment pair shared end to end scores 1) [-].",
    ),
    (
        "decision.clean_candidates",
        "When none of the strongest candidates is consistent once refined, up to this many more are refined: the best of those the coarse test found clean (none of either scan's surface in the other's free space, at least min_agreeing_m agreeing) that the strongest crowded out. A wrong pose that lays long walls over each other explains more at the coarse tolerance, contradictions and all, than the truth of a pair that shares little [-]. 0: none.",
    ),
    (
        "decision.clean_min_evidence",
        "A pose only those found counts only when, refined, it is still clean and its evidence (surface agreeing minus 10x surface in the other's free space) is at least this share of both scans' surface [-].",
    ),
    (
        "decision.full_rotation_point_peaks",
        "At each of the strongest `point_rotations` rotations, this many hypotheses more from point pairs (two points on a surface, their normals agreeing, vote for the translation that puts one on the other): where two scans share shelves, desks and door frames rather than walls long enough for a segment in both, line pairs and edge points miss the translation; they count as found by the full rotations [-]. 0: none.",
    ),
    (
        "decision.point_rotations",
        "The rotations the point pairs vote at, the strongest first (ranked as the full rotations are). For tilted sensors too, which see furniture and door frames more than long walls [-].",
    ),
    ("decision.refined", "Distinct consistent hypotheses refined, at most [-] …"),
    ("decision.min_coarse_share", "… each with at least this share of the strongest one's coarse evidence (surface agreeing minus 3x surface contradicting, at the coarse tolerances) [-]."),
    ("decision.distinct_m", "Two poses farther apart than this are distinct [m] …"),
    ("decision.distinct_deg", "… or turned more than this [deg]."),
        (
        "decision.ambiguity_ratio",
        "A distinct alternative (determined or not) with at least this share of the best one's evidence (surface agreeing minus 10x surface in the other's free space) makes the result ambiguous [-].",
    ),
    (
        "decision.min_hidden_support",
        "Least support of a match between two sensors hidden from each other (each behind a surface the other measured) [-]. (At 0.35, in the five pair reports, it made four right answers ambiguous, supports 0.22-0.34 in cluttered labs, and caught one wrong one, support 0.17; at 0.2 it catches that one alone.)",
    ),
    (
        "decision.violation_slack",
        "An alternative counts only when its violation ratio exceeds the best's by at most this [-]: it contradicts the scans no more than the answer does, up to noise and passers-by.",
    ),
    (
        "decision.doubt_contradiction_weight",
        "An alternative also makes the result ambiguous when it has ambiguity_ratio of the best one's evidence counted with surface in the other's free space weighted this much instead of 10x: an answer that puts a metre of one scan where the other saw free space is in doubt when a pose that contradicts less explains a fair part as much (most false matches this catches are a room's 180-degree twin) [-].",
    ),
    (
        "decision.forgiven_doubt_min_agreeing_m",
        "At that weight, a candidate too weak to be a match itself (agreeing on less than min_agreeing_m) is weighed against an answer agreeing on at least this much with the answer's passers-by forgiven (small objects within passer_by_m the other scan does not confirm at it): five people in a scan put half a metre to a metre and a half of a right answer's surface in the other's free space. Below this, anything in free space still leaves so little overlap about as likely as the answer. Level sensors only [m].",
    ),
    (
        "decision.outexplained_max_violation_m",
        "A distinct alternative that agrees on more surface than the answer (after the slide search and the evidence scan) also makes it ambiguous when it puts at most this much surface in the other sensor's free space, however much cleaner the answer is: a shifted pose that explains more and contradicts only a few decimetres says the scans fit in more than one place along the same walls [m] …",
    ),
    (
        "decision.outexplained_max_turn_deg",
        "… and is turned at most this from the answer [deg].",
    ),
    (
        "decision.min_agreeing_m",
        "Least agreeing surface (both scans together) for a match [m].",
    ),
        (
        "decision.min_support",
        "Least support (share of both scans' surface confirmed by the other) for a match [-].",
    ),
    ("decision.max_position_std_m", "Largest position standard deviation of a match, along its weakest direction [m]."),
    ("decision.max_heading_std_deg", "Largest heading standard deviation of a match [deg]."),
    (
        "decision.slide_steps",
        "Starts either side of the answer, along its least certain direction, from which a narrow refinement looks for a better optimum nearby (a corridor's wide first gate can pull the refinement a few decimetres along it) [-]. 0: no search.",
    ),
    ("decision.slide_step_m", "Spacing of those starts, and the narrow refinement's first gate [m]."),
    (
        "decision.slide_across_anisotropy",
        "Where the answer's position deviation along its least certain direction is under this many times that across it, the slide search starts across that direction too: with the position about as certain along every direction, the least certain one points anywhere, and a truth 0.3 m across it is out of reach [-]. 1 or less: along it only.",
    ),
    (
        "decision.scan_reach_m",
        "Where the answer's position is at least twice as uncertain along one direction as across it (a corridor), the evidence is sampled every 2 cm up to this far either side along it and the best sample refined with a 5 cm gate: a true pose's basin there can be too narrow for the slide search [m]. 0: no scan.",
    ),
    (
        "decision.rival_reach_m",
        "Where the answer's position is at least twice as uncertain along one direction as across it, the evidence is also sampled every 5 cm from distinct_m out to this far either side along it; the best sample on each side, tested in full, that rivals the answer makes it ambiguous: down a corridor whose walls have a few small bumps the covariance can look pinned while a pose a metre along explains nearly as much [m]. 0: no rival scan.",
    ),
    (
        "decision.corridor_reach_m",
        "When no candidate is consistent, the coarse test is also sampled every 0.2 m up to this far either side along the line of each candidate found by votes that lies along a corridor's walls (its position twice as uncertain along one direction as across it), and the best local maxima are refined as candidates beyond the votes: in a corridor the two scans' segments of one wall need not share any length at the truth, so the translation along it has no vote peak. Level sensors only [m]. 0: no search.",
    ),
    (
        "decision.passer_by_m",
        "A distinct alternative also makes the answer ambiguous when it would rival it but for passers-by: small objects (groups no longer than this end to end) in the other sensor's free space that the other scan does not confirm at the answer, forgiven in both. With people about, the pose that hides them in the other's shadow is cleaner than the truth and every twin. The forgiven rival must then contradict at most 0.1 m more than the answer and be acceptable by itself; only ever a doubt [m]. 0: off.",
    ),
    ("decision.alternatives", "Alternatives reported [-]."),
];

/// The first lines of [`defaults_toml`].
const HEADER: &str = "\
# lidarmap configuration: the parameters of `lidarmap register`, with their defaults.
# Every key is optional; a missing key keeps its default, an unknown key is an error.
# Units are in brackets: [m], [deg], [-] for counts and ratios.
";

/// Every parameter with its default value, each key and table preceded by its comment.
pub fn defaults_toml() -> String {
    let plain = toml::to_string(&RegisterParams::default())
        .expect("RegisterParams serialises to TOML: it holds only numbers and tables");
    let mut out = String::from(HEADER);
    let mut table = String::new();
    let mut commented_tables: Vec<String> = Vec::new();
    for line in plain.lines() {
        match line_key(line) {
            Some(LineKey::Table(name)) => {
                table = name.to_string();
                out.push('\n');
                // A parent table with no keys of its own (`features`) has no header line: its
                // comment goes above its first child's.
                for (end, _) in name.match_indices('.').chain([(name.len(), "")]) {
                    let prefix = &name[..end];
                    if !commented_tables.iter().any(|t| t == prefix) {
                        commented_tables.push(prefix.to_string());
                        push_comment(&mut out, prefix);
                    }
                }
            }
            Some(LineKey::Key(key)) => push_comment(&mut out, &dotted(&table, key)),
            None => {}
        }
        if !line.trim().is_empty() {
            out.push_str(line);
            out.push('\n');
        }
    }
    out
}

/// Parses a configuration file's text; `path` is only used in errors.
pub fn parse_config(text: &str, path: &Path) -> Result<RegisterParams, ConfigError> {
    let params: RegisterParams = toml::from_str(text).map_err(|e| ConfigError::Parse {
        path: path.to_path_buf(),
        line: e.span().map_or(1, |span| line_of(text, span.start)),
        // toml's messages may span lines; an error is one line.
        reason: e.message().trim().lines().collect::<Vec<_>>().join("; "),
    })?;
    params.validate().map_err(|source| ConfigError::Invalid {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(params)
}

/// Reads and parses a configuration file (see [`parse_config`]).
pub fn load_config(path: impl AsRef<Path>) -> Result<RegisterParams, ConfigError> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_config(&text, path)
}

/// What a line of serialised TOML declares.
enum LineKey<'a> {
    /// `[a.b]`
    Table(&'a str),
    /// `key = value`
    Key(&'a str),
}

/// The table or key a line of `toml::to_string` output declares.
fn line_key(line: &str) -> Option<LineKey<'_>> {
    let line = line.trim();
    if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
        return Some(LineKey::Table(name.trim()));
    }
    let (key, _) = line.split_once('=')?;
    Some(LineKey::Key(key.trim()))
}

fn dotted(table: &str, key: &str) -> String {
    if table.is_empty() {
        key.to_string()
    } else {
        format!("{table}.{key}")
    }
}

fn comment(key: &str) -> Option<&'static str> {
    COMMENTS.iter().find(|(k, _)| *k == key).map(|(_, c)| *c)
}

fn push_comment(out: &mut String, key: &str) {
    // A key without a comment is caught by the unit test; the file stays valid without it.
    if let Some(c) = comment(key) {
        out.push_str("# ");
        out.push_str(c);
        out.push('\n');
    }
}

/// The 1-based line of byte offset `offset` in `text`.
fn line_of(text: &str, offset: usize) -> usize {
    let end = offset.min(text.len());
    1 + text.as_bytes()[..end]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeSet;

    /// Every dotted table and key of a TOML value.
    fn dotted_keys(prefix: &str, table: &toml::Table, out: &mut BTreeSet<String>) {
        for (k, v) in table {
            let key = dotted(prefix, k);
            if let toml::Value::Table(t) = v {
                dotted_keys(&key, t, out);
            }
            out.insert(key);
        }
    }

    #[test]
    fn every_key_has_a_comment_and_every_comment_a_key() {
        let value = toml::Table::try_from(RegisterParams::default()).unwrap();
        let mut keys = BTreeSet::new();
        dotted_keys("", &value, &mut keys);
        let commented: BTreeSet<String> = COMMENTS.iter().map(|(k, _)| k.to_string()).collect();
        let missing: Vec<_> = keys.difference(&commented).collect();
        let stale: Vec<_> = commented.difference(&keys).collect();
        assert!(missing.is_empty(), "keys without a comment: {missing:?}");
        assert!(
            stale.is_empty(),
            "comments for keys that do not exist: {stale:?}"
        );
        assert_eq!(COMMENTS.len(), commented.len(), "a key is listed twice");
    }

    #[test]
    fn defaults_toml_parses_back_to_the_defaults() {
        let text = defaults_toml();
        let params = parse_config(&text, Path::new("defaults.toml")).unwrap();
        assert_eq!(params, RegisterParams::default());
    }

    #[test]
    fn every_key_line_follows_a_comment_line() {
        let text = defaults_toml();
        let lines: Vec<&str> = text.lines().collect();
        for (i, line) in lines.iter().enumerate() {
            if !line.is_empty() && !line.starts_with('#') {
                assert!(
                    i > 0 && lines[i - 1].starts_with("# "),
                    "no comment above {line:?}"
                );
            }
        }
        assert!(text.contains(
            "# Feature extraction (§3.3).\n# Grouping of neighbouring points (§3.3.1).\n[features.grouping]\n"
        ));
        for (_, c) in COMMENTS {
            assert_eq!(
                text.matches(&format!("# {c}\n")).count(),
                1,
                "{c:?} not used once"
            );
        }
        assert!(text.contains("looser segments.\nt_lp_m = "));
    }

    #[test]
    fn unknown_key_names_file_line_and_key() {
        let text = "[score]\nbeta = 0.5\n\n[refine]\nmax_iteratons = 3\n";
        let e = parse_config(text, Path::new("site/lidarmap.toml")).unwrap_err();
        let msg = e.to_string();
        assert!(matches!(e, ConfigError::Parse { line: 5, .. }), "{msg}");
        assert!(msg.starts_with("site/lidarmap.toml:5: "), "{msg}");
        assert!(msg.contains("max_iteratons"), "{msg}");
        assert!(!msg.contains('\n'), "{msg}");
    }

    #[test]
    fn wrong_type_and_bad_syntax_give_the_line() {
        let e = parse_config("[score]\n\nbeta = \"high\"\n", Path::new("c.toml")).unwrap_err();
        assert!(matches!(e, ConfigError::Parse { line: 3, .. }), "{e}");
        let e = parse_config("[score\n", Path::new("c.toml")).unwrap_err();
        assert!(matches!(e, ConfigError::Parse { line: 1, .. }), "{e}");
    }

    #[test]
    fn out_of_range_value_is_reported_with_the_file() {
        let e = parse_config("[score]\nbeta = 2.0\n", Path::new("c.toml")).unwrap_err();
        assert!(matches!(e, ConfigError::Invalid { .. }), "{e}");
        assert!(
            e.to_string()
                .starts_with("c.toml: parameter `score.beta` = 2"),
            "{e}"
        );
    }

    #[test]
    fn partial_file_keeps_other_defaults_and_missing_file_names_it() {
        let params = parse_config("[refine]\nmax_iterations = 3\n", Path::new("c.toml")).unwrap();
        assert_eq!(params.refine.max_iterations, 3);
        assert_eq!(params.score, RegisterParams::default().score);
        let e = load_config("/nonexistent/lidarmap.toml").unwrap_err();
        assert!(
            e.to_string().starts_with("/nonexistent/lidarmap.toml: "),
            "{e}"
        );
    }
}
