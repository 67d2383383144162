//! `lidarmap bench accuracy | carmen | map`: the accuracy reports, tables by overlap band, and the
//! map-building benchmark, a table by site.

use crate::common::{init_threads, load_params, out, outln, parse_pose_error};
use anyhow::bail;
use anyhow::Context;
use lidarmap::eval::{
    carmen_pairs, evaluate, guessed_region, map_sites, map_sites_markdown, run_map_site, sim_pairs,
    AccuracyTable, Band, EvalPair, MapSiteParams, Outcome, SimPairParams, Tolerances,
    PLACED_TOL_DEG, PLACED_TOL_M,
};
use lidarmap::io::{to_csv_string, write_atomic};
use lidarmap::map::{SensorSpec, Site, SiteParams, NEAR_RADIUS_M, NEAR_TURN_DEG};
use lidarmap::register::{RegisterParams, Status};
use lidarmap::scan::Mount;
use std::num::NonZeroUsize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Arguments of `lidarmap bench`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Which report.
    #[command(subcommand)]
    pub report: Report,
}

/// The reports.
#[derive(Debug, clap::Subcommand)]
pub enum Report {
    /// Simulated UTM-30LX-EW pairs in the bundled worlds and the real floor maps.
    Accuracy(AccuracyArgs),
    /// Real SICK scan pairs from CARMEN logs with corrected poses.
    Carmen(CarmenArgs),
    /// Map building: simulated sites of 8, 20 and 50 wall-mounted sensors in the bundled floor
    /// and the real floor maps, timed, with each sensor's error.
    Map(MapArgs),
}

/// Options shared by both reports.
#[derive(Debug, clap::Args)]
pub struct Common {
    /// Folder with the third-party data (map-*/, carmen-*/) [default: ../shared/data if present].
    #[arg(long, value_name = "DIR")]
    pub data: Option<PathBuf>,
    /// Configuration file (TOML; see `lidarmap config --defaults`).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Seed of every random choice; several, comma separated, pool the pairs each draws (the
    /// defaults were tuned on seed 1: others are held out).
    #[arg(long, value_delimiter = ',', default_values_t = [1u64], value_name = "SEED")]
    pub seed: Vec<u64>,
    /// Worker threads for each registration [default: all cores]; pairs run one after another so
    /// the times are those of one registration.
    #[arg(long, value_name = "N")]
    pub threads: Option<NonZeroUsize>,
    /// Also list every pair, each with its number, false `matched` ones marked.
    #[arg(long)]
    pub verbose: bool,
    /// Give each pair a rough guess ERR_M metres and ERR_DEG degrees off its truth (a random
    /// direction and sign per pair, from the seed) and search only within --near-radius and
    /// --near-turn of it (`register --near`), e.g. 0.5,10.
    #[arg(long, value_name = "ERR_M,ERR_DEG", value_parser = parse_pose_error)]
    pub near_error: Option<(f64, f64)>,
    /// The searched region's radius around each guess [m].
    #[arg(long, value_name = "M", default_value_t = NEAR_RADIUS_M, requires = "near_error")]
    pub near_radius: f64,
    /// The searched region's turn around each guess [deg].
    #[arg(long, value_name = "DEG", default_value_t = NEAR_TURN_DEG, requires = "near_error")]
    pub near_turn: f64,
    /// Write every pair the report counts against the registration (a false `matched`, or a
    /// pair that overlaps and is not correct) into this folder: `pair-NNN/a.csv`, `b.csv` and a
    /// `site.toml` with the mountings, plus `pairs.md` listing each with its truth. Files are
    /// replaced atomically.
    #[arg(long, value_name = "DIR")]
    pub export: Option<PathBuf>,
}

/// Arguments of `bench accuracy`.
#[derive(Debug, clap::Args)]
pub struct AccuracyArgs {
    #[command(flatten)]
    pub common: Common,
    /// Random wall placements per world.
    #[arg(long, default_value_t = SimPairParams::default().placements_per_world)]
    pub placements: usize,
    /// Pairs per world and overlap band, at most.
    #[arg(long, default_value_t = SimPairParams::default().pairs_per_band)]
    pub per_band: usize,
    /// Walking people per scan.
    #[arg(long, default_value_t = 0)]
    pub people: usize,
    /// Scans recorded per sensor, each with its own people, fused by the per-beam median.
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub fuse: usize,
    /// Tilted sensors: each at a height of 0.5–2.5 m, pitched 5–20° nose down, known to the
    /// registration (floor hits removed).
    #[arg(long)]
    pub tilted: bool,
}

/// Arguments of `bench carmen`.
#[derive(Debug, clap::Args)]
pub struct CarmenArgs {
    #[command(flatten)]
    pub common: Common,
    /// Pairs per log and overlap band, at most.
    #[arg(long, default_value_t = 6)]
    pub per_band: usize,
}

/// Arguments of `bench map`.
#[derive(Debug, clap::Args)]
pub struct MapArgs {
    /// Folder with the real floor maps (map-*/) [default: ../shared/data if present].
    #[arg(long, value_name = "DIR")]
    pub data: Option<PathBuf>,
    /// Worker threads [default: all cores]; the pairs of a site register in parallel.
    #[arg(long, value_name = "N")]
    pub threads: Option<NonZeroUsize>,
    /// Configuration file (TOML; see `lidarmap config --defaults`).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Seed of every random choice.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Sensors per site, comma separated.
    #[arg(long, value_delimiter = ',', default_values_t = MapSiteParams::default().sizes)]
    pub sizes: Vec<usize>,
    /// Only these worlds (floor, intel-lab, willow-garage, utexas-gdc-2, utexas-gdc-3,
    /// yujin-office, yujin-room), comma separated [default: all].
    #[arg(long, value_delimiter = ',', value_name = "NAME")]
    pub worlds: Vec<String>,
    /// Least overlap of a new sensor with one already placed, in [0, 1].
    #[arg(long, default_value_t = MapSiteParams::default().min_overlap)]
    pub min_overlap: f64,
    /// Tilted sensors at the same places: each at a height of 0.5–2.5 m, pitched 5–20° nose
    /// down, known to the registration (floor hits removed).
    #[arg(long)]
    pub tilted: bool,
}

/// The bundled world whose pairs are ambiguous by design.
const DESIGNED_AMBIGUOUS: &str = "corridor";

/// Default location of the shared data, relative to the working directory.
const DEFAULT_DATA: &str = "../shared/data";

/// Runs one report and prints it.
pub fn run(args: Args) -> anyhow::Result<()> {
    match args.report {
        Report::Accuracy(a) => {
            if a.fuse == 0 {
                bail!("--fuse 0: at least one scan per sensor");
            }
            // Before drawing the pairs, which run on the pool too.
            init_threads(a.common.threads)?;
            let data = data_dir(&a.common, false)?;
            let pairs = drawn(&a.common.seed, |seed| {
                sim_pairs(
                    data.as_deref(),
                    &SimPairParams {
                        placements_per_world: a.placements,
                        pairs_per_band: a.per_band,
                        people: a.people,
                        fused_scans: a.fuse,
                        tilted: a.tilted,
                        seed,
                    },
                )
            });
            let fused = if a.fuse > 1 {
                format!(", median of {} scans per sensor", a.fuse)
            } else {
                String::new()
            };
            let tilted = if a.tilted { "tilted, " } else { "" };
            let title = format!(
                "Simulated UTM-30LX-EW pairs ({tilted}{} people per scan{fused}; real maps: {})",
                a.people,
                data.as_deref()
                    .map_or("absent".to_string(), |d| d.display().to_string())
            );
            report(&title, &pairs, &a.common, Tolerances::SIMULATED)
        }
        Report::Carmen(c) => {
            let Some(data) = data_dir(&c.common, true)? else {
                bail!("no data folder: pass --data DIR (the folder holding carmen-*/)");
            };
            init_threads(c.common.threads)?;
            let pairs = drawn(&c.common.seed, |seed| carmen_pairs(&data, c.per_band, seed));
            if pairs.pairs.is_empty() {
                bail!("{}: no CARMEN logs found", data.display());
            }
            let title = format!("Real CARMEN scan pairs ({})", data.display());
            report(&title, &pairs, &c.common, Tolerances::REAL)
        }
        Report::Map(m) => map_report(m),
    }
}

/// `bench map`: builds every site, printing a row as each finishes, then the table.
fn map_report(args: MapArgs) -> anyhow::Result<()> {
    init_threads(args.threads)?;
    if !(0.0..=1.0).contains(&args.min_overlap) {
        bail!("--min-overlap {} is not in [0, 1]", args.min_overlap);
    }
    let params = SiteParams {
        register: load_params(args.config.as_deref())?,
        ..SiteParams::default()
    };
    let data = data_dir_of(args.data.as_ref(), false)?;
    let site_params = MapSiteParams {
        sizes: args.sizes,
        min_overlap: args.min_overlap,
        seed: args.seed,
        worlds: args.worlds,
        tilted: args.tilted,
        ..MapSiteParams::default()
    };
    let started = Instant::now();
    let sites = map_sites(data.as_deref(), &site_params);
    if sites.is_empty() {
        bail!("no site: check --worlds and --sizes");
    }
    eprintln!(
        "{} sites simulated in {:.1} s",
        sites.len(),
        started.elapsed().as_secs_f64()
    );
    let mut outcomes = Vec::with_capacity(sites.len());
    for site in &sites {
        let bar = indicatif::ProgressBar::new(0).with_message(site.name.clone());
        let progress = |done: usize, total: usize| {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
        };
        let outcome = run_map_site(site, &params, &progress)
            .with_context(|| format!("mapping {}", site.name))?;
        bar.finish_and_clear();
        eprintln!(
            "{}: {} of {} placed in {:.2} s",
            outcome.site,
            outcome.placed,
            outcome.sensors,
            outcome.time_ms / 1e3
        );
        outcomes.push(outcome);
    }
    outln!(
        "## Map building ({}seed {}, {} threads; real maps: {})
",
        if site_params.tilted { "tilted, " } else { "" },
        site_params.seed,
        rayon::current_num_threads(),
        data.as_deref()
            .map_or("absent".to_string(), |d| d.display().to_string())
    );
    out!("{}", map_sites_markdown(&outcomes));
    outln!(
        "\nErrors: of the placed sensors other than the reference, against the truth. `off`: \
         placed more than {PLACED_TOL_M} m or {PLACED_TOL_DEG}° off. Time: build_map (every \
         pair registered, vote, loop check, optimisation, free-space check), not the simulation."
    );
    Ok(())
}

/// Pairs drawn with each seed, in seed order, each with its seed and its number among that
/// seed's pairs (what its rough guess is drawn from, as in a report of that seed alone).
struct Drawn {
    pairs: Vec<EvalPair>,
    origin: Vec<(u64, usize)>,
}

fn drawn(seeds: &[u64], draw: impl Fn(u64) -> Vec<EvalPair>) -> Drawn {
    let mut all = Drawn {
        pairs: Vec::new(),
        origin: Vec::new(),
    };
    for &seed in seeds {
        let pairs = draw(seed);
        all.origin.extend((0..pairs.len()).map(|i| (seed, i)));
        all.pairs.extend(pairs);
    }
    all
}

fn data_dir(common: &Common, required: bool) -> anyhow::Result<Option<PathBuf>> {
    data_dir_of(common.data.as_ref(), required)
}

fn data_dir_of(data: Option<&PathBuf>, required: bool) -> anyhow::Result<Option<PathBuf>> {
    match data {
        Some(d) if d.is_dir() => Ok(Some(d.clone())),
        Some(d) => bail!("{}: not a folder", d.display()),
        None if Path::new(DEFAULT_DATA).is_dir() => Ok(Some(PathBuf::from(DEFAULT_DATA))),
        None if required => Ok(None),
        None => Ok(None),
    }
}

fn report(
    title: &str,
    drawn: &Drawn,
    common: &Common,
    tolerances: Tolerances,
) -> anyhow::Result<()> {
    let pairs = &drawn.pairs;
    let params = load_params(common.config.as_deref())?;
    let started = Instant::now();
    let near = |i: usize| {
        common.near_error.map(|error| {
            let (seed, index) = drawn.origin[i];
            guessed_region(
                &pairs[i],
                index,
                seed,
                error,
                (common.near_radius, common.near_turn),
            )
        })
    };
    // Warm-up: the first registration pays for page faults and thread start-up.
    if let Some(p) = pairs.first() {
        evaluate(p, &params, near(0).as_ref());
    }
    let all: Vec<Outcome> = (0..pairs.len())
        .map(|i| evaluate(&pairs[i], &params, near(i).as_ref()))
        .collect();
    let elapsed_s = started.elapsed().as_secs_f64();
    if let Some(dir) = &common.export {
        export(dir, pairs, &all, &tolerances, &params)?;
    }
    // The periodic corridor is ambiguous by design: it is judged on its own (never a false
    // match), not counted in the bands' correct rates. Pairs keep their number in the report
    // (their order) for the verbose list and the export.
    let (designed, counted): (Vec<usize>, Vec<usize>) =
        (0..all.len()).partition(|&i| all[i].source == DESIGNED_AMBIGUOUS);
    let outcomes: Vec<Outcome> = counted.iter().map(|&i| all[i].clone()).collect();
    let table = AccuracyTable::new(&outcomes, tolerances);
    match common.near_error {
        Some((m, deg)) => outln!(
            "## {title}, each from a guess {m} m and {deg}° off, searched within {} m and {}°\n",
            common.near_radius,
            common.near_turn
        ),
        None => outln!("## {title}\n"),
    }
    outln!(
        "{} pairs from {} sources, {}, {} threads, {elapsed_s:.1} s\n",
        outcomes.len(),
        sources(&outcomes).len() + usize::from(!designed.is_empty()),
        seeds_label(&common.seed),
        rayon::current_num_threads(),
    );
    out!("{}", table.to_markdown());
    outln!();
    outln!(
        "Where the truth itself puts more of one scan in the other's free space than an answer may \
         (a scene changed between the scans, a person in one) or shares too little, no answer \
         of the method's can be it:\n"
    );
    out!("{}", table.truth_markdown());
    outln!();
    if !designed.is_empty() {
        let count = |s: Status| designed.iter().filter(|&&i| all[i].status == s).count();
        let wrong = designed
            .iter()
            .filter(|&&i| is_false_match(&all[i], &tolerances))
            .count();
        outln!(
            "Periodic corridor (ambiguous by design, not in the table): {} pairs: {} ambiguous, {} no_match, {} matched ({} of them false).\n",
            designed.len(),
            count(Status::Ambiguous),
            count(Status::NoMatch),
            count(Status::Matched),
            wrong
        );
    }
    outln!("| source | pairs | matched | false matched |");
    outln!("|---|---:|---:|---:|");
    for s in sources(&outcomes) {
        let mine: Vec<&Outcome> = outcomes.iter().filter(|o| o.source == s).collect();
        let matched = mine.iter().filter(|o| o.status == Status::Matched).count();
        let wrong = mine
            .iter()
            .filter(|o| is_false_match(o, &tolerances))
            .count();
        outln!("| {s} | {} | {matched} | {wrong} |", mine.len());
    }
    if common.verbose {
        outln!();
        outln!("| # | source | overlap | status | error m | error ° | score | truth score | truth violations | implied overlap | doubt |");
        outln!("|---:|---|---:|---|---:|---:|---:|---:|---:|---:|---|");
        for &i in counted.iter().chain(&designed) {
            let o = &all[i];
            let (dt, dr) = o.error.unwrap_or((f64::NAN, f64::NAN));
            let flag = if is_false_match(o, &tolerances) {
                " **false**"
            } else {
                ""
            };
            outln!(
                "| {i} | {} | {:.2} | {}{flag} | {dt:.3} | {:.2} | {:.3} | {:.3} | {:.3} | {:.3} | {:?} |",
                o.source,
                o.overlap,
                o.status,
                dr.to_degrees(),
                o.score,
                o.truth_score,
                o.truth_violation,
                o.implied_overlap,
                o.doubt
            );
        }
    }
    Ok(())
}

/// "seed 1", or "seeds 2, 3, 4".
fn seeds_label(seeds: &[u64]) -> String {
    let list: Vec<String> = seeds.iter().map(u64::to_string).collect();
    match list.len() {
        1 => format!("seed {}", list[0]),
        _ => format!("seeds {}", list.join(", ")),
    }
}

/// True when the report counts the outcome against the registration: a false `matched`, or a
/// pair that overlaps (and is not ambiguous by design) without a correct `matched`.
fn counts_against(o: &Outcome, t: &Tolerances) -> bool {
    is_false_match(o, t)
        || (o.source != DESIGNED_AMBIGUOUS && Band::of(o.overlap) != Band::None && !t.correct(o))
}

/// `--export DIR`: each pair the report counts against the registration as two CSV scans and a
/// site file (with the mountings and any configuration overrides), and `pairs.md` listing them
/// with their truth, so `lidarmap register` or `lidarmap map` can rerun any of them.
fn export(
    dir: &Path,
    pairs: &[EvalPair],
    outcomes: &[Outcome],
    tolerances: &Tolerances,
    params: &RegisterParams,
) -> anyhow::Result<()> {
    let mut list = String::from(
        "# Pairs counted against the registration\n\n\
         `truth`: B's pose in A's frame. Rerun one with `lidarmap register pair-NNN/a.csv \
         pair-NNN/b.csv` and the row's mount flags (plus the report's `--config`, if it had \
         one), or with `lidarmap map pair-NNN/site.toml -o OUT` (mountings and configuration \
         included).\n\n\
         | # | source | overlap | status | error m | error ° | truth x m | truth y m | truth θ ° | mount flags |\n\
         |---:|---|---:|---|---:|---:|---:|---:|---:|---|\n",
    );
    let mut written = 0;
    for (i, (pair, o)) in pairs.iter().zip(outcomes).enumerate() {
        if !counts_against(o, tolerances) {
            continue;
        }
        let sub = dir.join(format!("pair-{i:03}"));
        std::fs::create_dir_all(&sub).with_context(|| format!("creating {}", sub.display()))?;
        let truth = &pair.a_from_b;
        let header = format!(
            "# lidarmap bench export, pair {i} ({}, overlap {:.3}): B's true pose in A's frame x = {} m, y = {} m, theta = {} deg\n",
            pair.source,
            pair.overlap,
            truth.x,
            truth.y,
            truth.theta.to_degrees()
        );
        let mut sensors = Vec::new();
        for (name, file, scan, mount) in [
            ("A", "a.csv", &pair.a, &pair.mounts.0),
            ("B", "b.csv", &pair.b, &pair.mounts.1),
        ] {
            let path = sub.join(file);
            write_atomic(&path, (header.clone() + &to_csv_string(scan)).as_bytes())?;
            sensors.push(SensorSpec {
                height_m: mount.height_m,
                pitch_rad: mount.pitch_rad,
                ..SensorSpec::level(name, path)
            });
        }
        let site = Site {
            sensors,
            reference: 0,
            pairs: Vec::new(),
            params: SiteParams {
                register: params.clone(),
                ..SiteParams::default()
            },
        };
        write_atomic(&sub.join("site.toml"), site.to_toml(&sub).as_bytes())?;
        let (dt, dr) = o.error.unwrap_or((f64::NAN, f64::NAN));
        let mounts = mount_flags(&pair.mounts);
        list.push_str(&format!(
            "| {i} | {} | {:.3} | {}{} | {dt:.3} | {:.2} | {:.4} | {:.4} | {:.3} | {mounts} |\n",
            pair.source,
            pair.overlap,
            o.status,
            if is_false_match(o, tolerances) {
                " (false)"
            } else {
                ""
            },
            dr.to_degrees(),
            truth.x,
            truth.y,
            truth.theta.to_degrees()
        ));
        written += 1;
    }
    write_atomic(&dir.join("pairs.md"), list.as_bytes())?;
    eprintln!("exported {written} pairs to {}", dir.display());
    Ok(())
}

/// The `lidarmap register` flags of a pair's mountings, at full precision; "–" for two level sensors at
/// unknown heights.
fn mount_flags(mounts: &(Mount, Mount)) -> String {
    let mut flags = Vec::new();
    for (which, m) in [("a", &mounts.0), ("b", &mounts.1)] {
        if let Some(h) = m.height_m {
            flags.push(format!("--height-{which} {h}"));
        }
        if m.pitch_rad != 0.0 {
            flags.push(format!("--pitch-{which} {}", m.pitch_rad.to_degrees()));
        }
    }
    if flags.is_empty() {
        "–".to_string()
    } else {
        format!("`{}`", flags.join(" "))
    }
}

fn is_false_match(o: &Outcome, t: &Tolerances) -> bool {
    o.status == Status::Matched && !t.correct(o)
}

fn sources(outcomes: &[Outcome]) -> Vec<String> {
    let mut s: Vec<String> = Vec::new();
    for o in outcomes {
        if !s.contains(&o.source) {
            s.push(o.source.clone());
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mount_flags_give_register_what_the_site_file_gives_map() {
        assert_eq!(mount_flags(&(Mount::LEVEL, Mount::LEVEL)), "–");
        let tilted = Mount {
            height_m: Some(1.25),
            pitch_rad: 10f64.to_radians(),
        };
        let flags = mount_flags(&(Mount::LEVEL, tilted));
        assert!(
            flags.starts_with("`--height-b 1.25 --pitch-b 10"),
            "{flags}"
        );
        assert!(!flags.contains("-a "), "{flags}");
    }
}
