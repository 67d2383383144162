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
