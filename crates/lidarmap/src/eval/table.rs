//! The accuracy table: outcomes binned by true overlap.

use crate::eval::Outcome;
use crate::register::Status;

/// Overlap bands of the report: none, 0–20, 20–30, 30–50, 50–100 %.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Band {
    /// Below 1 %: nothing in common.
    None,
    /// 1–20 %.
    Low,
    /// 20–30 %.
    Small,
    /// 30–50 %.
    Medium,
    /// 50–100 %.
    High,
}

/// Overlap below this is "none" [-].
const NONE_BELOW: f64 = 0.01;

impl Band {
    /// Every band, in table order.
    pub const ALL: [Band; 5] = [Band::None, Band::Low, Band::Small, Band::Medium, Band::High];

    /// The band of an overlap in [0, 1].
    pub fn of(overlap: f64) -> Band {
        match overlap {
            o if o < NONE_BELOW => Band::None,
            o if o < 0.2 => Band::Low,
            o if o < 0.3 => Band::Small,
            o if o < 0.5 => Band::Medium,
            _ => Band::High,
        }
    }

    /// The band's label.
    pub fn label(&self) -> &'static str {
        match self {
            Band::None => "none",
            Band::Low => "0–20 %",
            Band::Small => "20–30 %",
            Band::Medium => "30–50 %",
            Band::High => "50–100 %",
        }
    }
}

/// What counts as correct and precise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerances {
    /// Correct: within this [m] …
    pub correct_m: f64,
    /// … and this [deg].
    pub correct_deg: f64,
    /// Precise: within this [m] …
    pub precise_m: f64,
    /// … and this [deg].
    pub precise_deg: f64,
}

impl Tolerances {
    /// The simulated report's: correct ≤ 0.30 m and 3°, precise ≤ 5 cm and 0.5°.
    pub const SIMULATED: Tolerances = Tolerances {
        correct_m: 0.30,
        correct_deg: 3.0,
        precise_m: 0.05,
        precise_deg: 0.5,
    };
    /// The real-data report's: the reference poses are good to a few cm, so precise is ≤ 10 cm
    /// and 1°.
    pub const REAL: Tolerances = Tolerances {
        correct_m: 0.30,
        correct_deg: 3.0,
        precise_m: 0.10,
        precise_deg: 1.0,
    };

    fn within(&self, error: (f64, f64), m: f64, deg: f64) -> bool {
        error.0 <= m && error.1.to_degrees() <= deg
    }

    /// True when `o` is a `matched` result within the correct tolerance.
    pub fn correct(&self, o: &Outcome) -> bool {
        o.status == Status::Matched
            && o.error
                .is_some_and(|e| self.within(e, self.correct_m, self.correct_deg))
    }
}

/// One band's row.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Row {
    /// Pairs in the band.
    pub pairs: usize,
    /// `matched` results.
    pub matched: usize,
    /// `matched` and within the correct tolerance.
    pub correct: usize,
    /// `matched` and within the precise tolerance.
    pub precise: usize,
    /// `matched` but outside the correct tolerance.
    pub false_matched: usize,
    /// `ambiguous` results.
    pub ambiguous: usize,
    /// `no_match` results.
    pub no_match: usize,
    /// Median wall time [ms].
    pub median_ms: f64,
    /// ICP from identity within the correct tolerance.
    pub icp_correct: usize,
    /// Pairs whose truth passes the test `register` asks of an answer
    /// ([`Outcome::truth_consistent`]).
    pub truth_consistent: usize,
    /// Of those, `matched` within the correct tolerance.
    pub correct_where_consistent: usize,
}

/// `n` of `d` as a percentage with one decimal, "—" for none of none.
fn percent(n: usize, d: usize) -> String {
    if d == 0 {
        "—".to_string()
    } else {
        format!("{:.1} %", 100.0 * n as f64 / d as f64)
    }
}

/// Outcomes binned by overlap.
#[derive(Debug, Clone, PartialEq)]
pub struct AccuracyTable {
    /// One row per band, in [`Band::ALL`] order.
    pub rows: Vec<(Band, Row)>,
    /// The tolerances used.
    pub tolerances: Tolerances,
}

impl AccuracyTable {
    /// Bins outcomes.
    pub fn new(outcomes: &[Outcome], tolerances: Tolerances) -> AccuracyTable {
        let t = tolerances;
        let rows = Band::ALL
            .iter()
            .map(|&band| {
                let mine: Vec<&Outcome> = outcomes
                    .iter()
                    .filter(|o| Band::of(o.overlap) == band)
                    .collect();
                let mut row = Row {
                    pairs: mine.len(),
                    ..Row::default()
                };
                for o in &mine {
                    if o.truth_consistent {
                        row.truth_consistent += 1;
                        row.correct_where_consistent += usize::from(t.correct(o));
                    }
                    match o.status {
                        Status::Matched => {
                            row.matched += 1;
                            let e = o.error.unwrap_or((f64::INFINITY, f64::INFINITY));
                            if t.within(e, t.correct_m, t.correct_deg) {
                                row.correct += 1;
                            } else {
                                row.false_matched += 1;
                            }
                            if t.within(e, t.precise_m, t.precise_deg) {
                                row.precise += 1;
                            }
                        }
                        Status::Ambiguous => row.ambiguous += 1,
                        Status::NoMatch => row.no_match += 1,
                    }
                    if t.within(o.icp_error, t.correct_m, t.correct_deg) {
                        row.icp_correct += 1;
                    }
                }
                let mut times: Vec<f64> = mine.iter().map(|o| o.time_ms).collect();
                times.sort_by(f64::total_cmp);
                row.median_ms = times.get(times.len() / 2).copied().unwrap_or(f64::NAN);
                (band, row)
            })
            .collect();
        AccuracyTable { rows, tolerances }
    }

    /// The table in Markdown.
    pub fn to_markdown(&self) -> String {
        let t = &self.tolerances;
        let mut s = format!(
            "| overlap | pairs | correct (≤ {:.2} m, ≤ {:.0}°) | precise (≤ {:.0} cm, ≤ {:.1}°) | false `matched` | ambiguous | no_match | median ms | ICP from identity correct |\n",
            t.correct_m,
            t.correct_deg,
            t.precise_m * 100.0,
            t.precise_deg
        );
        s.push_str("|---|---:|---:|---:|---:|---:|---:|---:|---:|\n");
        for (band, r) in &self.rows {
            let (correct, precise) = if *band == Band::None {
                ("n/a".to_string(), "n/a".to_string())
            } else {
                (percent(r.correct, r.pairs), percent(r.precise, r.pairs))
            };
            s.push_str(&format!(
                "| {} | {} | {} | {} | {} | {} | {} | {:.1} | {} |\n",
                band.label(),
                r.pairs,
                correct,
                precise,
                percent(r.false_matched, r.pairs),
                percent(r.ambiguous, r.pairs),
                percent(r.no_match, r.pairs),
                r.median_ms,
                if *band == Band::None {
                    "n/a".to_string()
                } else {
                    percent(r.icp_correct, r.pairs)
                },
            ));
        }
        s
    }

    /// What the free-space test allows, in Markdown: per band with overlap, the share of pairs
    /// whose truth passes the test `register` asks of an answer, and the correct rate among
    /// those and among the rest. Where the truth fails it, the method cannot find it: the
    /// first rate is about the most the method can reach, the second says how much of that it
    /// does.
    pub fn truth_markdown(&self) -> String {
        let mut s = String::from(
            "| overlap | truth passes the free-space test | correct where it passes | correct where it fails |\n|---|---:|---:|---:|\n",
        );
        for (band, r) in self.rows.iter().filter(|(band, _)| *band != Band::None) {
            let failing = r.pairs - r.truth_consistent;
            s.push_str(&format!(
                "| {} | {} | {} | {} |\n",
                band.label(),
                percent(r.truth_consistent, r.pairs),
                percent(r.correct_where_consistent, r.truth_consistent),
                percent(r.correct - r.correct_where_consistent, failing),
            ));
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn outcome(overlap: f64, status: Status, error: Option<(f64, f64)>) -> Outcome {
        Outcome {
            source: "t".into(),
            overlap,
            status,
            error,
            time_ms: 1.0,
            icp_error: (10.0, 1.0),
            score: 0.0,
            implied_overlap: 0.0,
            truth_score: 0.0,
            truth_violation: 0.0,
            truth_consistent: false,
            doubt: None,
        }
    }

    #[test]
    fn bins_and_counts_by_hand() {
        let outcomes = [
            outcome(0.0, Status::NoMatch, None),
            outcome(0.0, Status::Matched, Some((5.0, 0.1))),
            outcome(0.4, Status::Matched, Some((0.01, 0.001))),
            outcome(0.45, Status::Matched, Some((0.2, 0.01))),
            outcome(0.35, Status::Ambiguous, Some((0.0, 0.0))),
        ];
        let t = AccuracyTable::new(&outcomes, Tolerances::SIMULATED);
        let none = &t.rows[0].1;
        assert_eq!((none.pairs, none.false_matched, none.no_match), (2, 1, 1));
        let medium = &t.rows[3].1;
        assert_eq!(
            (
                medium.pairs,
                medium.correct,
                medium.precise,
                medium.ambiguous
            ),
            (3, 2, 1, 1)
        );
        assert!(t
            .to_markdown()
            .contains("| 30–50 % | 3 | 66.7 % | 33.3 % |"));
    }

    #[test]
    fn the_correct_rate_is_split_by_whether_the_truth_passes_the_free_space_test() {
        let with_truth = |status, error: Option<(f64, f64)>, consistent| Outcome {
            truth_consistent: consistent,
            ..outcome(0.4, status, error)
        };
        let right = Some((0.01, 0.001));
        let outcomes = [
            with_truth(Status::Matched, right, true),
            with_truth(Status::NoMatch, None, true),
            with_truth(Status::Matched, Some((3.0, 0.0)), true),
            with_truth(Status::Matched, right, false),
            with_truth(Status::NoMatch, None, false),
            // No overlap: not in this table.
            Outcome {
                truth_consistent: true,
                ..outcome(0.0, Status::NoMatch, None)
            },
        ];
        let t = AccuracyTable::new(&outcomes, Tolerances::SIMULATED);
        let medium = &t.rows[3].1;
        assert_eq!(
            (medium.truth_consistent, medium.correct_where_consistent),
            (3, 1)
        );
        let md = t.truth_markdown();
        assert!(
            md.contains("| 30–50 % | 60.0 % | 33.3 % | 50.0 % |"),
            "{md}"
        );
        assert!(md.contains("| 0–20 % | — | — | — |"), "{md}");
        assert!(!md.contains("| none |"), "{md}");
    }

    #[test]
    fn bands_by_hand() {
        assert_eq!(Band::of(0.0), Band::None);
        assert_eq!(Band::of(0.05), Band::Low);
        assert_eq!(Band::of(0.2), Band::Small);
        assert_eq!(Band::of(0.3), Band::Medium);
        assert_eq!(Band::of(0.5), Band::High);
    }
}
