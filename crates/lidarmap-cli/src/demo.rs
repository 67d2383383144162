//! `lidarmap demo`: the main job on a bundled simulated site, with the truth to compare against.
//!
//! Simulates one scan per wall-mounted sensor of a bundled world (by default the 204 m² floor
//! with eight sensors, as in the method's evaluation), writes them and a site file into the
//! output folder (so `lidarmap map OUT/site.toml` reruns it), builds the map, writes every output
//! and prints each sensor's estimated pose next to its error against the truth.

use crate::common::{init_threads, out, outln, parse_pose_error};
use crate::map::{summary, with_progress, written, RunArgs};
use anyhow::Context;
use lidarmap::io::{to_csv_string, write_atomic};
use lidarmap::map::{
    build_map, load_site, placement_errors, rough_poses, simulate_site, write_outputs,
    SimulateOptions,
};
use lidarmap::sim::WorldKind;
use std::time::Instant;

/// Arguments of `lidarmap demo`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// World: room, l-corridor, corridor, office or floor.
    #[arg(long, default_value = "floor")]
    pub world: WorldKind,
    /// Use only the world's first N sensors [default: all].
    #[arg(long, value_name = "N")]
    pub sensors: Option<usize>,
    /// Walking people in the scene (the same crowd in every sensor's scan).
    #[arg(long, default_value_t = 0)]
    pub people: usize,
    /// Tilted sensors: each at a height of 0.5–2.5 m, pitched 5–20° nose down.
    #[arg(long)]
    pub tilted: bool,
    /// Give every sensor a rough pose ERR_M metres and ERR_DEG degrees off its true one (a
    /// seeded direction and sign each) in the site file, as a floor plan would: pairs are then
    /// searched near them (`near` in *Mapping a site*), e.g. 0.3,5.
    #[arg(long, value_name = "ERR_M,ERR_DEG", value_parser = parse_pose_error)]
    pub rough: Option<(f64, f64)>,
    /// Seed of the noise, dropouts, people and mountings.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    #[command(flatten)]
    pub run: RunArgs,
}

/// Simulates the site, maps it and compares with the truth.
pub fn run(args: Args) -> anyhow::Result<()> {
    init_threads(args.run.threads)?;
    let mut scenario = args.world.scenario();
    if let Some(n) = args.sensors {
        let available = scenario.sensors.len();
        if !(2..=available).contains(&n) {
            anyhow::bail!(
                "--sensors {n}: world {} has {available} sensors; choose 2 to {available}",
                args.world
            );
        }
        scenario.sensors.truncate(n);
    }
    let options = SimulateOptions {
        people: args.people,
        tilted: args.tilted,
        seed: args.seed,
        ..Default::default()
    };
    let mut sim = simulate_site(&scenario, &options);
    if let Some(error) = args.rough {
        let rough = rough_poses(&sim, error, args.seed);
        for (spec, region) in sim.site.sensors.iter_mut().zip(rough) {
            spec.near = Some(region);
        }
    }
    // The scans and a site file, so that `lidarmap map OUT/site.toml` reruns the job.
    let out = &args.run.output;
    std::fs::create_dir_all(out.join("scans"))
        .with_context(|| format!("creating {}", out.join("scans").display()))?;
    for ((spec, scan), truth) in sim
        .site
        .sensors
        .iter()
        .zip(&sim.scans)
        .zip(&sim.world_from_sensor)
    {
        let header = format!(
            "# lidarmap demo --world {} --seed {}: sensor {}, world_from_sensor x = {:.4} m, y = {:.4} m, theta = {:.4} deg\n",
            args.world,
            args.seed,
            spec.name,
            truth.x,
            truth.y,
            truth.theta.to_degrees()
        );
        write_atomic(
            &out.join(&spec.scan),
            (header + &to_csv_string(scan)).as_bytes(),
        )?;
    }
    let site_toml = format!(
        "# lidarmap demo --world {}{}{}{} --seed {}: rerun with `lidarmap map {}`\n{}",
        args.world,
        if args.people > 0 {
            format!(" --people {}", args.people)
        } else {
            String::new()
        },
        if args.tilted { " --tilted" } else { "" },
        args.rough
            .map_or(String::new(), |(m, deg)| format!(" --rough {m},{deg}")),
        args.seed,
        out.join("site.toml").display(),
        sim.site.to_toml(out)
    );
    write_atomic(&out.join("site.toml"), site_toml.as_bytes())?;
    // Map what was written, as `lidarmap map` would: the same files give the same answer.
    let site = load_site(out.join("site.toml"))?;
    let scans = site.read_scans().context("reading the scans back")?;

    let started = Instant::now();
    let result = with_progress(args.run.quiet, |progress| {
        build_map(&site, &scans, &site.params, progress)
    })
    .context("building the map")?;
    let time_s = started.elapsed().as_secs_f64();
    write_outputs(out, &result, &site.params)
        .with_context(|| format!("writing {}", out.display()))?;
    let errors = placement_errors(&result.map, result.reference, &sim.world_from_sensor);
    outln!(
        "lidarmap demo: world {}, {} sensors{}{}{}, seed {}",
        args.world,
        scenario.sensors.len(),
        if args.people > 0 {
            format!(", {} people", args.people)
        } else {
            String::new()
        },
        if args.tilted { ", tilted" } else { "" },
        args.rough.map_or(String::new(), |(m, deg)| format!(
            ", rough poses {m} m and {deg}° off"
        )),
        args.seed
    );
    out!("{}", summary(&result, time_s, Some(&errors)));
    let placed: Vec<(f64, f64)> = errors.iter().flatten().copied().collect();
    if let Some(worst) = placed.iter().map(|e| e.0).reduce(f64::max) {
        let worst_deg = placed.iter().map(|e| e.1).fold(0.0, f64::max).to_degrees();
        outln!(
            "error against the truth: worst {:.3} m, {:.2}° over {} placed sensors",
            worst,
            worst_deg,
            placed.len()
        );
    }
    out!("{}", written(out));
    Ok(())
}
