//! The one integration-test binary: a module per area.

mod capture;
mod io;
mod io_rosbag2;
mod map;
mod outputs;
mod pose_graph;
// The ROS 2 recordings the io unit tests write too: `.db3` and MCAP writers, rosbag2's schema.
#[path = "../../src/io/test_support/recordings.rs"]
mod recordings;
mod register;
mod sim;

/// The shared evaluation data (`../shared/data` beside the repository), or `None` with a
/// message when absent (a user's clone has none): the tests that read it skip.
fn data_dir() -> Option<std::path::PathBuf> {
    let dir = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data"));
    if dir.is_dir() {
        Some(dir.to_path_buf())
    } else {
        eprintln!("skipped: no evaluation data at {}", dir.display());
        None
    }
}
