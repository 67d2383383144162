//! The merged map as SVG: every sensor's points in the world frame, the sensors, a grid, a scale
//! bar and a legend.
//!
//! Input: a [`MergedMap`] (world frame \[m\]). Output: self-contained SVG text, the world seen from
//! above with y up (SVG's y points down, so every y is flipped), scaled so the map spans about
//! [`PLOT_WIDTH_PX`]:
//! 1. a light grid every 1 m (5 m, 50 m for big sites) and the title with counts;
//! 2. each sensor's points as one path of round dots in its [`sensor_colour`], subsampled evenly
//!    per sensor when the map has more than [`MAX_SVG_POINTS`];
//! 3. each placed sensor as a × in its colour with a heading tick along its x axis and its name
//!    (`<g class="sensor">`);
//! 4. a scale bar and a legend in columns: colour, name and point count of every sensor, placed
//!    or not.
//!
//! [`map_svg_with`] draws an [`Overlay`] as well: points ringed (points in another sensor's free
//! space, say) after step 2, and other poses a sensor might have as dashed crosses after step 3,
//! each with a legend entry.
//!
//! Numbers are written with fixed precision, so the same input gives the same bytes.
//! Complexity: O(points + sensors).

use super::{escape_xml, fmt_len, hex, scale_bar_m, sensor_colour, subsample, Extent};
use crate::geometry::{Point, Pose2};
use crate::map::MergedMap;
use std::fmt::Write;

/// Width the map's extent is scaled to \[px\].
pub const PLOT_WIDTH_PX: f64 = 1000.0;
/// Most points drawn in all; beyond it every sensor is subsampled evenly.
pub const MAX_SVG_POINTS: usize = 200_000;
/// Tallest the plot may get, for long narrow sites \[px\].
const MAX_PLOT_HEIGHT_PX: f64 = 1400.0;
/// Space around everything \[px\].
const MARGIN_PX: f64 = 20.0;
/// Height of the title band above the plot \[px\].
const TITLE_BAND_PX: f64 = 44.0;
/// Height of the scale bar band below the plot \[px\].
const SCALE_BAND_PX: f64 = 34.0;
/// One legend row \[px\] and one legend column \[px\].
const LEGEND_ROW_PX: f64 = 18.0;
const LEGEND_COL_PX: f64 = 240.0;
/// Longest name shown in the legend \[chars\]; longer ones end in "…" (the full name is the tooltip).
const LEGEND_NAME_CHARS: usize = 24;
/// Narrowest picture, so the legend has room \[px\].
const MIN_WIDTH_PX: f64 = 2.0 * LEGEND_COL_PX + 2.0 * MARGIN_PX;
/// Dot diameter of a point \[px\].
const POINT_D_PX: f64 = 2.4;
/// Half the arm of a sensor's × \[px\], and the length of its heading tick \[px\].
const CROSS_PX: f64 = 6.0;
const HEADING_PX: f64 = 18.0;
/// Grid lines.
const GRID_GREY: &str = "#e6e6e6";
/// Ringed points: the ring's diameter \[px\] and colour.
const RING_D_PX: f64 = 7.0;
const RING_COLOUR: &str = "#d00000";

/// Marks drawn over a map picture by [`map_svg_with`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Overlay {
    /// World points to ring \[m\].
    pub rings: Vec<Point>,
    /// What the rings mean, for the legend (no entry when there are no rings).
    pub rings_label: String,
    /// Other poses a sensor might have, each drawn as a dashed cross in the sensor's colour with
    /// its label: (index into the placements, world pose \[m, rad\], label).
    pub ghosts: Vec<(usize, Pose2, String)>,
}

/// The mapping from the world frame \[m\] to picture coordinates \[px\], y flipped.
struct Frame {
    extent: Extent,
    scale: f64,
    width_px: f64,
}

impl Frame {
    fn new(extent: Extent) -> Frame {
        let scale = (PLOT_WIDTH_PX / extent.width_m()).min(MAX_PLOT_HEIGHT_PX / extent.height_m());
        let width_px = (extent.width_m() * scale + 2.0 * MARGIN_PX).max(MIN_WIDTH_PX);
        Frame {
            extent,
            scale,
            width_px,
        }
    }

    fn x(&self, x_m: f64) -> f64 {
        MARGIN_PX + (x_m - self.extent.min_x) * self.scale
    }

    fn y(&self, y_m: f64) -> f64 {
        MARGIN_PX + TITLE_BAND_PX + (self.extent.max_y - y_m) * self.scale
    }

    /// The y of the plot's bottom edge \[px\].
    fn plot_bottom(&self) -> f64 {
        self.y(self.extent.min_y)
    }
}

/// A self-contained SVG of the merged map (see the module docs).
pub fn map_svg(map: &MergedMap, title: &str) -> String {
    map_svg_with(map, title, &Overlay::default())
}

/// [`map_svg`] with `overlay` drawn over it; the picture's extent takes in the ghosts too.
pub fn map_svg_with(map: &MergedMap, title: &str, overlay: &Overlay) -> String {
    let ghost_points = overlay.ghosts.iter().map(|(_, p, _)| Point::new(p.x, p.y));
    let f = Frame::new(Extent::of_map_and(map, ghost_points));
    let columns = ((f.width_px - 2.0 * MARGIN_PX) / LEGEND_COL_PX)
        .floor()
        .max(1.0) as usize;
    let entries = map.placements.len() + usize::from(!overlay.rings.is_empty());
    let rows = entries.div_ceil(columns);
    let height = f.plot_bottom() + SCALE_BAND_PX + rows as f64 * LEGEND_ROW_PX + MARGIN_PX;
    let (width, title) = (f.width_px, escape_xml(title));
    let drawn = subsample(map, MAX_SVG_POINTS);
    let mut s = String::with_capacity(16 * drawn.iter().map(Vec::len).sum::<usize>() + 4096);
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width:.0}" height="{height:.0}" viewBox="0 0 {width:.0} {height:.0}" font-family="sans-serif" font-size="12">"#
    );
    let _ = writeln!(s, "<title>{title}</title>");
    let _ = writeln!(s, r##"<rect width="100%" height="100%" fill="#ffffff"/>"##);
    let _ = writeln!(
        s,
        r#"<text x="{MARGIN_PX:.0}" y="{:.0}" font-size="16" class="title">{title}</text>"#,
        MARGIN_PX + 14.0
    );
    let _ = writeln!(
        s,
        r##"<text x="{MARGIN_PX:.0}" y="{:.0}" fill="#555555" class="counts">{}</text>"##,
        MARGIN_PX + 32.0,
        counts_line(map, &drawn)
    );
    push_grid(&mut s, &f);
    push_points(&mut s, &f, map, &drawn);
    push_rings(&mut s, &f, &overlay.rings);
    push_sensors(&mut s, &f, map);
    push_ghosts(&mut s, &f, &overlay.ghosts);
    push_scale_bar(&mut s, &f);
    push_legend(&mut s, &f, map, overlay, columns);
    s.push_str("</svg>\n");
    s
}

/// "N sensors, M placed, P points", plus how many are drawn when subsampled.
fn counts_line(map: &MergedMap, drawn: &[Vec<usize>]) -> String {
    let placed = map
        .placements
        .iter()
        .filter(|p| p.world_from_sensor.is_some())
        .count();
    let total: usize = map.clouds.iter().map(|c| c.hits_world.len()).sum();
    let shown: usize = drawn.iter().map(Vec::len).sum();
    let mut line = format!(
        "{} sensors, {placed} placed, {total} points",
        map.placements.len()
    );
    if shown < total {
        let _ = write!(line, " ({shown} drawn)");
    }
    line
}

/// Step 1: a light grid line at every multiple of the grid step, as one path.
fn push_grid(s: &mut String, f: &Frame) {
    let e = &f.extent;
    let (xs, ys) = e.grid_lines();
    let mut d = String::new();
    for x in xs {
        let _ = write!(d, "M{:.2} {:.2}V{:.2}", f.x(x), f.y(e.max_y), f.y(e.min_y));
    }
    for y in ys {
        let _ = write!(d, "M{:.2} {:.2}H{:.2}", f.x(e.min_x), f.y(y), f.x(e.max_x));
    }
    let _ = writeln!(
        s,
        r#"<path class="grid" d="{d}" stroke="{GRID_GREY}" stroke-width="1" fill="none"/>"#
    );
}

/// Step 2: each cloud as one path of zero-length round-capped segments (one dot per point).
fn push_points(s: &mut String, f: &Frame, map: &MergedMap, drawn: &[Vec<usize>]) {
    for (cloud, keep) in map.clouds.iter().zip(drawn) {
        let mut d = String::with_capacity(16 * keep.len());
        for p in keep.iter().map(|&i| cloud.hits_world[i]) {
            if p.x.is_finite() && p.y.is_finite() {
                let _ = write!(d, "M{:.1} {:.1}h0", f.x(p.x), f.y(p.y));
            }
        }
        let _ = writeln!(
            s,
            r#"<path class="points" data-sensor="{}" d="{d}" stroke="{}" stroke-width="{POINT_D_PX}" stroke-linecap="round" fill="none"/>"#,
            cloud.sensor,
            hex(sensor_colour(cloud.sensor))
        );
    }
}

/// Step 2b: the overlay's rings, as one path of circles.
fn push_rings(s: &mut String, f: &Frame, rings: &[Point]) {
    if rings.is_empty() {
        return;
    }
    let r = RING_D_PX / 2.0;
    let mut d = String::with_capacity(40 * rings.len());
    for p in rings.iter().filter(|p| p.x.is_finite() && p.y.is_finite()) {
        let _ = write!(
            d,
            "M{:.1} {:.1}a{r} {r} 0 1 0 {:.1} 0a{r} {r} 0 1 0 {:.1} 0",
            f.x(p.x) - r,
            f.y(p.y),
            2.0 * r,
            -2.0 * r
        );
    }
    let _ = writeln!(
        s,
        r#"<path class="rings" d="{d}" stroke="{RING_COLOUR}" stroke-width="1.5" fill="none"/>"#
    );
}

/// Step 3: every placed sensor as a × with a heading tick and its name.
fn push_sensors(s: &mut String, f: &Frame, map: &MergedMap) {
    for (i, placement) in map.placements.iter().enumerate() {
        let Some(pose) = placement.world_from_sensor.filter(|p| p.is_finite()) else {
            continue;
        };
        push_cross(s, f, i, &pose, &placement.name, "sensor", "");
    }
}

/// Step 3b: the overlay's ghosts, as dashed crosses.
fn push_ghosts(s: &mut String, f: &Frame, ghosts: &[(usize, Pose2, String)]) {
    for (i, pose, label) in ghosts.iter().filter(|g| g.1.is_finite()) {
        push_cross(
            s,
            f,
            *i,
            pose,
            label,
            "ghost",
            r#" stroke-dasharray="3 2" opacity="0.7""#,
        );
    }
}

/// A sensor's × at `pose` with a heading tick and `label`, in sensor `i`'s colour; `style` is
/// extra attributes of the strokes.
fn push_cross(
    s: &mut String,
    f: &Frame,
    i: usize,
    pose: &Pose2,
    label: &str,
    class: &str,
    style: &str,
) {
    let (x, y) = (f.x(pose.x), f.y(pose.y));
    let (hx, hy) = (
        x + HEADING_PX * pose.theta.cos(),
        y - HEADING_PX * pose.theta.sin(),
    );
    let c = CROSS_PX;
    let _ = writeln!(
        s,
        r##"<g class="{class}" data-sensor="{i}"><path d="M{:.2} {:.2}L{:.2} {:.2}M{:.2} {:.2}L{:.2} {:.2}M{x:.2} {y:.2}L{hx:.2} {hy:.2}" stroke="{}" stroke-width="2.5" stroke-linecap="round" fill="none"{style}/><text x="{:.2}" y="{:.2}" stroke="#ffffff" stroke-width="3" paint-order="stroke">{}</text></g>"##,
        x - c,
        y - c,
        x + c,
        y + c,
        x - c,
        y + c,
        x + c,
        y - c,
        hex(sensor_colour(i)),
        x + c + 3.0,
        y - c - 2.0,
        escape_xml(label)
    );
}

/// Step 4a: the scale bar below the plot's left corner.
fn push_scale_bar(s: &mut String, f: &Frame) {
    let len_m = scale_bar_m(f.extent.width_m());
    let (x0, x1) = (MARGIN_PX, MARGIN_PX + len_m * f.scale);
    let y = f.plot_bottom() + 18.0;
    let _ = writeln!(
        s,
        r##"<path class="scale" d="M{x0:.2} {:.2}V{y:.2}H{x1:.2}V{:.2}" stroke="#000000" stroke-width="2" fill="none"/>"##,
        y - 5.0,
        y - 5.0
    );
    let _ = writeln!(
        s,
        r#"<text x="{:.2}" y="{:.2}">{} m (grid {} m)</text>"#,
        x1 + 6.0,
        y + 4.0,
        fmt_len(len_m),
        fmt_len(f.extent.grid_step_m())
    );
}

/// Step 4b: the legend, filled column by column; unplaced sensors get an open ring; the
/// overlay's rings, if any, the last entry.
fn push_legend(s: &mut String, f: &Frame, map: &MergedMap, overlay: &Overlay, columns: usize) {
    let entries = map.placements.len() + usize::from(!overlay.rings.is_empty());
    let rows = entries.div_ceil(columns).max(1);
    let top = f.plot_bottom() + SCALE_BAND_PX + LEGEND_ROW_PX / 2.0;
    let mut counts = vec![0usize; map.placements.len()];
    for c in &map.clouds {
        if let Some(n) = counts.get_mut(c.sensor) {
            *n += c.hits_world.len();
        }
    }
    let _ = writeln!(s, r#"<g class="legend">"#);
    for (i, p) in map.placements.iter().enumerate() {
        let x = MARGIN_PX + (i / rows) as f64 * LEGEND_COL_PX;
        let y = top + (i % rows) as f64 * LEGEND_ROW_PX;
        let colour = hex(sensor_colour(i));
        let fill = if p.world_from_sensor.is_some() {
            colour.as_str()
        } else {
            "none"
        };
        let mut name: String = p.name.chars().take(LEGEND_NAME_CHARS).collect();
        if p.name.chars().count() > LEGEND_NAME_CHARS {
            name.push('…');
        }
        let what = match p.world_from_sensor {
            Some(_) => format!("{} pts", counts[i]),
            None => "not placed".to_string(),
        };
        let _ = writeln!(
            s,
            r#"<g class="legend-entry"><title>{}</title><circle cx="{:.2}" cy="{y:.2}" r="5" fill="{fill}" stroke="{colour}" stroke-width="2"/><text x="{:.2}" y="{:.2}">{} ({what})</text></g>"#,
            escape_xml(&p.name),
            x + 6.0,
            x + 16.0,
            y + 4.0,
            escape_xml(&name)
        );
    }
    if !overlay.rings.is_empty() {
        let i = map.placements.len();
        let x = MARGIN_PX + (i / rows) as f64 * LEGEND_COL_PX;
        let y = top + (i % rows) as f64 * LEGEND_ROW_PX;
        let _ = writeln!(
            s,
            r#"<g class="legend-entry"><circle cx="{:.2}" cy="{y:.2}" r="{:.1}" fill="none" stroke="{RING_COLOUR}" stroke-width="1.5"/><text x="{:.2}" y="{:.2}">{} ({})</text></g>"#,
            x + 6.0,
            RING_D_PX / 2.0,
            x + 16.0,
            y + 4.0,
            escape_xml(&overlay.rings_label),
            overlay.rings.len()
        );
    }
    s.push_str("</g>\n");
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Point, Pose2};
    use crate::map::{Placement, SensorCloud};

    fn placement(name: &str, pose: Option<Pose2>) -> Placement {
        Placement {
            name: name.into(),
            world_from_sensor: pose,
            height_m: None,
            pitch_rad: 0.0,
            covariance: [[0.0; 3]; 3],
            note: None,
        }
    }

    fn cloud(sensor: usize, n: usize) -> SensorCloud {
        SensorCloud {
            sensor,
            world_from_sensor: Pose2::IDENTITY,
            origin_z_m: 0.0,
            hits_world: (0..n).map(|i| Point::new(i as f64 * 1e-3, 1.0)).collect(),
            hits_z_m: vec![0.0; n],
        }
    }

    #[test]
    fn big_maps_are_subsampled_per_sensor() {
        let map = MergedMap {
            placements: vec![
                placement("big", Some(Pose2::IDENTITY)),
                placement("small", Some(Pose2::new(1.0, 0.0, 0.0))),
            ],
            clouds: vec![cloud(0, 300_000), cloud(1, 1000)],
        };
        let drawn = subsample(&map, MAX_SVG_POINTS);
        assert_eq!(drawn[1].len(), 1000, "the small sensor keeps every point");
        assert_eq!(drawn[0].len() + drawn[1].len(), MAX_SVG_POINTS);
        assert!(drawn[0].windows(2).all(|w| w[0] < w[1]));
        let svg = map_svg(&map, "big");
        assert_eq!(svg.matches("h0").count(), MAX_SVG_POINTS);
        assert!(svg.contains("301000 points (200000 drawn)"));
    }

    #[test]
    fn y_is_up_and_empty_maps_draw() {
        let f = Frame::new(Extent {
            min_x: 0.0,
            min_y: 0.0,
            max_x: 10.0,
            max_y: 5.0,
        });
        assert!(f.y(4.0) < f.y(1.0) && f.x(4.0) > f.x(1.0));
        assert!((f.x(10.0) - f.x(0.0) - PLOT_WIDTH_PX).abs() < 1e-9);
        let empty = MergedMap {
            placements: vec![],
            clouds: vec![],
        };
        let svg = map_svg(&empty, "");
        assert!(svg.starts_with("<svg") && svg.ends_with("</svg>\n"));
        assert!(!svg.contains("NaN") && !svg.contains("inf"));
    }
}
