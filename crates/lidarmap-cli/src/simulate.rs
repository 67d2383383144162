//! `lidarmap simulate`: a scan of a bundled world from one of its wall-mounted sensors, as CSV.

use crate::common::outln;
use anyhow::Context;
use lidarmap::io::{to_csv_string, write_atomic};
use lidarmap::sim::{simulate_scan, People, SensorModel, WorldKind};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::path::PathBuf;

/// Radius of a simulated person [m].
const PERSON_RADIUS_M: f64 = 0.2;

/// Arguments of `lidarmap simulate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// World: room, l-corridor, corridor, office or floor.
    #[arg(long, default_value = "office")]
    pub world: WorldKind,
    /// Which of the world's sensors (0-based).
    #[arg(long, default_value_t = 0)]
    pub sensor: usize,
    /// Walking people in the scan.
    #[arg(long, default_value_t = 0)]
    pub people: usize,
    /// Seed of the noise, dropouts and people.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output CSV (angle_deg,range_m).
    #[arg(short, long, value_name = "FILE")]
    pub output: PathBuf,
}

/// Simulates the scan and writes it.
pub fn run(args: Args) -> anyhow::Result<()> {
    let scenario = args.world.scenario();
    let Some((name, world_from_sensor)) = scenario.sensors.get(args.sensor) else {
        anyhow::bail!(
            "world {} has {} sensors; --sensor {} does not exist",
            args.world,
            scenario.sensors.len(),
            args.sensor
        );
    };
    let mut rng = ChaCha8Rng::seed_from_u64(args.seed);
    let people = People::new(args.people, PERSON_RADIUS_M).sample(&scenario.world, &mut rng);
    let scan = simulate_scan(
        &scenario.world,
        world_from_sensor,
        &SensorModel::utm30lx(),
        &people,
        &mut rng,
    );
    let mut text = format!(
        "# lidarmap simulate --world {} --sensor {} --people {} --seed {}\n# sensor {name}: world_from_sensor x = {:.4} m, y = {:.4} m, theta = {:.4} deg\n",
        args.world,
        args.sensor,
        args.people,
        args.seed,
        world_from_sensor.x,
        world_from_sensor.y,
        world_from_sensor.theta.to_degrees()
    );
    text.push_str(&to_csv_string(&scan));
    write_atomic(&args.output, text.as_bytes())
        .with_context(|| format!("writing {}", args.output.display()))?;
    outln!(
        "{}: {} beams, {} returns, sensor {name} of {}",
        args.output.display(),
        scan.len(),
        scan.valid_count(),
        args.world
    );
    Ok(())
}
