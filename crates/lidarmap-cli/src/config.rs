//! `lidarmap config`: print the default configuration, or check a configuration file.

use crate::common::{out, outln};
use anyhow::Context;
use clap::ArgGroup;
use std::path::PathBuf;

/// Arguments of `lidarmap config`.
#[derive(Debug, clap::Args)]
#[command(group(ArgGroup::new("action").required(true).args(["defaults", "check"])))]
pub struct Args {
    /// Print every parameter with its default value and a comment (TOML).
    #[arg(long)]
    pub defaults: bool,
    /// Check a configuration file: syntax, unknown keys and value ranges; prints "ok".
    #[arg(long, value_name = "FILE")]
    pub check: Option<PathBuf>,
}

/// Prints the defaults or checks a file.
pub fn run(args: Args) -> anyhow::Result<()> {
    if let Some(path) = args.check {
        lidarmap::config::load_config(&path).context("checking the configuration")?;
        outln!("ok");
    } else {
        out!("{}", lidarmap::config::defaults_toml());
    }
    Ok(())
}
