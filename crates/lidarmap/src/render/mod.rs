//! Pictures of scans, features and whole maps, for people checking what the matcher saw and
//! what it built.
//!
//! - [`features_svg`]: one scan's points, groups, segments and edge points (§3.3) as a
//!   self-contained SVG, in the sensor's frame with y up.
//! - [`map_svg`]: the merged map in the world frame, one colour per sensor, with the sensors,
//!   a grid, a scale bar and a legend.
//! - [`pair_svg`]: one registered pair in A's frame, the points each scan puts in the other's
//!   free space ringed and the alternatives drawn as dashed crosses: why it came out as it did.
//! - [`map_png`]: the same picture rasterised directly (no SVG renderer), and [`PngLayout`] to
//!   find where a world point is drawn.
//! - [`report_html`]: one self-contained page with the map, the sensor and pair tables, the
//!   warnings and the config.
//!
//! Every sensor has one colour everywhere, [`sensor_colour`] (the PLY writer uses it too).
//! Output is deterministic: the same input gives the same bytes (numbers at fixed precision, no
//! timestamps), so pictures can be compared as text or as decoded pixels.

mod html;
mod map_svg;
mod pair_svg;
mod png;
mod svg;

pub use html::{report_html, PairRow};
pub use map_svg::{map_svg, map_svg_with, Overlay};
pub use pair_svg::pair_svg;
pub use png::{map_png, PngLayout, PngParams};
pub use svg::features_svg;

use crate::map::MergedMap;

/// Scale bar lengths to choose from \[m\].
const SCALE_BARS_M: [f64; 12] = [
    0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0, 1000.0, 2000.0,
];
/// The golden angle, 360°·(1 − 1/φ): consecutive hues never repeat and stay far apart \[deg\].
const GOLDEN_ANGLE_DEG: f64 = 137.507_764;
/// OKLCH lightness of sensor `i` is entry `i mod 5` (0–1). Near hues of the golden-angle
/// sequence are 13, 21 or 34 indices apart, never a multiple of 5, so they differ in lightness;
/// the range keeps every colour at ≥ 2.5:1 contrast against white.
const PALETTE_LIGHTNESS: [f64; 5] = [0.60, 0.42, 0.54, 0.66, 0.48];
/// OKLCH chroma asked for; lowered until the colour is inside the sRGB gamut.
const PALETTE_CHROMA: f64 = 0.20;
/// Steps in which the chroma is lowered towards grey.
const CHROMA_STEPS: u32 = 40;
/// Empty border around a map's extent \[m\].
const MAP_PAD_M: f64 = 1.0;
/// Map extents larger than this get a 5 m grid instead of a 1 m one \[m\].
const FINE_GRID_MAX_EXTENT_M: f64 = 60.0;
/// Map extents larger than this get a 50 m grid \[m\].
const COARSE_GRID_MAX_EXTENT_M: f64 = 600.0;

/// The colour of sensor `index` (its index in [`MergedMap::placements`]) as sRGB.
///
/// Hues step by the golden angle in OKLCH (Ottosson 2020, a perceptually even colour space) and
/// lightness cycles through five levels, so any 50 sensors stay distinguishable (CIELAB
/// ΔE ≥ 11 between every two) and readable on white.
pub fn sensor_colour(index: usize) -> [u8; 3] {
    let (sin_h, cos_h) = (index as f64 * GOLDEN_ANGLE_DEG).to_radians().sin_cos();
    let l = PALETTE_LIGHTNESS[index % PALETTE_LIGHTNESS.len()];
    let mut rgb = [l; 3];
    // From the full chroma down to grey (always in gamut): the first colour inside sRGB.
    for k in 0..=CHROMA_STEPS {
        let c = PALETTE_CHROMA * f64::from(CHROMA_STEPS - k) / f64::from(CHROMA_STEPS);
        rgb = oklab_to_linear_srgb(l, c * cos_h, c * sin_h);
        if rgb.iter().all(|v| (0.0..=1.0).contains(v)) {
            break;
        }
    }
    rgb.map(encode_srgb)
}

/// Oklab (L, a, b) to linear sRGB, by Ottosson's published matrices.
fn oklab_to_linear_srgb(l: f64, a: f64, b: f64) -> [f64; 3] {
    let l_ = (l + 0.396_337_777_4 * a + 0.215_803_757_3 * b).powi(3);
    let m_ = (l - 0.105_561_345_8 * a - 0.063_854_172_8 * b).powi(3);
    let s_ = (l - 0.089_484_177_5 * a - 1.291_485_548_0 * b).powi(3);
    [
        4.076_741_662_1 * l_ - 3.307_711_591_3 * m_ + 0.230_969_929_2 * s_,
        -1.268_438_004_6 * l_ + 2.609_757_401_1 * m_ - 0.341_319_396_5 * s_,
        -0.004_196_086_3 * l_ - 0.703_418_614_7 * m_ + 1.707_614_701_0 * s_,
    ]
}

/// A linear sRGB channel (0–1) to its 8-bit gamma-encoded value.
fn encode_srgb(v: f64) -> u8 {
    let v = v.clamp(0.0, 1.0);
    let e = if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    };
    (255.0 * e).round() as u8
}

/// `#rrggbb`.
pub(crate) fn hex(rgb: [u8; 3]) -> String {
    format!("#{:02x}{:02x}{:02x}", rgb[0], rgb[1], rgb[2])
}

/// `text` with the five XML special characters escaped (also right for HTML text and
/// attribute values).
pub(crate) fn escape_xml(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            // Control characters other than tab and newline are not allowed in XML 1.0.
            c if c.is_control() && c != '\t' && c != '\n' => out.push(' '),
            c => out.push(c),
        }
    }
    out
}

/// A length for a label: whole metres without decimals, else one decimal.
pub(crate) fn fmt_len(m: f64) -> String {
    if m.fract() == 0.0 {
        format!("{m:.0}")
    } else {
        format!("{m:.1}")
    }
}

/// The longest round scale bar length up to a quarter of `width_m` \[m\].
pub(crate) fn scale_bar_m(width_m: f64) -> f64 {
    SCALE_BARS_M
        .iter()
        .copied()
        .take_while(|&l| l <= width_m / 4.0)
        .last()
        .unwrap_or(SCALE_BARS_M[0])
}

/// The world-frame box a map picture shows \[m\]: every finite hit and placed sensor, padded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Extent {
    pub min_x: f64,
    pub min_y: f64,
    pub max_x: f64,
    pub max_y: f64,
}

impl Extent {
    /// The padded box around everything drawn; a box around the origin for an empty map.
    pub fn of_map(map: &MergedMap) -> Extent {
        Extent::of_map_and(map, std::iter::empty())
    }

    /// [`of_map`](Self::of_map) taking in `more` points too.
    pub fn of_map_and(
        map: &MergedMap,
        more: impl Iterator<Item = crate::geometry::Point>,
    ) -> Extent {
        let hits = map.clouds.iter().flat_map(|c| c.hits_world.iter().copied());
        let sensors = map
            .placements
            .iter()
            .filter_map(|p| p.world_from_sensor)
            .map(|pose| crate::geometry::Point::new(pose.x, pose.y));
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in hits.chain(sensors).chain(more) {
            if p.x.is_finite() && p.y.is_finite() {
                lo = [lo[0].min(p.x), lo[1].min(p.y)];
                hi = [hi[0].max(p.x), hi[1].max(p.y)];
            }
        }
        if lo[0] > hi[0] {
            (lo, hi) = ([0.0; 2], [0.0; 2]);
        }
        Extent {
            min_x: lo[0] - MAP_PAD_M,
            min_y: lo[1] - MAP_PAD_M,
            max_x: hi[0] + MAP_PAD_M,
            max_y: hi[1] + MAP_PAD_M,
        }
    }

    pub fn width_m(&self) -> f64 {
        self.max_x - self.min_x
    }

    pub fn height_m(&self) -> f64 {
        self.max_y - self.min_y
    }

    /// Grid spacing: 1 m for rooms, 5 m for big sites, 50 m for campuses \[m\].
    pub fn grid_step_m(&self) -> f64 {
        match self.width_m().max(self.height_m()) {
            e if e > COARSE_GRID_MAX_EXTENT_M => 50.0,
            e if e > FINE_GRID_MAX_EXTENT_M => 5.0,
            _ => 1.0,
        }
    }

    /// The grid lines' world coordinates along x and along y \[m\].
    pub fn grid_lines(&self) -> (Vec<f64>, Vec<f64>) {
        let step = self.grid_step_m();
        let lines = |lo: f64, hi: f64| {
            ((lo / step).ceil() as i64..=(hi / step).floor() as i64)
                .map(|k| k as f64 * step)
                .collect()
        };
        (lines(self.min_x, self.max_x), lines(self.min_y, self.max_y))
    }
}

/// Indices of the points to draw of each cloud so that at most `max_total` are drawn in all:
/// every cloud keeps min(n, cap) points for the largest common cap that fits, evenly spaced.
pub(crate) fn subsample(map: &MergedMap, max_total: usize) -> Vec<Vec<usize>> {
    let counts: Vec<usize> = map.clouds.iter().map(|c| c.hits_world.len()).collect();
    let total: usize = counts.iter().sum();
    let cap = if total <= max_total {
        usize::MAX
    } else {
        // Water filling: the largest cap with Σ min(nᵢ, cap) ≤ max_total.
        let (mut lo, mut hi) = (0, counts.iter().copied().max().unwrap_or(0));
        while lo < hi {
            let mid = (lo + hi).div_ceil(2);
            if counts.iter().map(|&n| n.min(mid)).sum::<usize>() <= max_total {
                lo = mid;
            } else {
                hi = mid - 1;
            }
        }
        lo
    };
    counts
        .iter()
        .map(|&n| {
            let k = n.min(cap);
            (0..k).map(|i| i * n / k.max(1)).collect()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// WCAG relative luminance of an 8-bit sRGB colour.
    fn luminance(rgb: [u8; 3]) -> f64 {
        let lin = |v: u8| {
            let v = f64::from(v) / 255.0;
            if v <= 0.040_45 {
                v / 12.92
            } else {
                ((v + 0.055) / 1.055).powf(2.4)
            }
        };
        0.2126 * lin(rgb[0]) + 0.7152 * lin(rgb[1]) + 0.0722 * lin(rgb[2])
    }

    #[test]
    fn fifty_sensor_colours_stay_apart_and_readable_on_white() {
        let colours: Vec<[u8; 3]> = (0..50).map(sensor_colour).collect();
        let mut closest = f64::INFINITY;
        for (i, a) in colours.iter().enumerate() {
            for b in &colours[i + 1..] {
                let d2: f64 = (0..3)
                    .map(|k| (f64::from(a[k]) - f64::from(b[k])).powi(2))
                    .sum();
                closest = closest.min(d2.sqrt());
            }
            let contrast = 1.05 / (luminance(*a) + 0.05);
            assert!(
                contrast >= 2.5,
                "colour {i} {a:?}: contrast {contrast:.2} on white"
            );
        }
        // Golden-angle hues in HSL with two lightness levels come within 11 of each other.
        assert!(closest > 20.0, "closest colours {closest:.1} apart");
    }

    #[test]
    fn oklab_grey_and_white() {
        assert_eq!(
            oklab_to_linear_srgb(1.0, 0.0, 0.0).map(encode_srgb),
            [255; 3]
        );
        let grey = oklab_to_linear_srgb(0.5, 0.0, 0.0).map(encode_srgb);
        assert!(grey[0] == grey[1] && grey[1] == grey[2], "{grey:?}");
        assert_eq!(hex([255, 8, 171]), "#ff08ab");
    }

    #[test]
    fn scale_bar_and_escape() {
        assert_eq!(scale_bar_m(10.0), 2.0);
        assert_eq!(scale_bar_m(0.1), 0.5);
        assert_eq!(escape_xml("a<b&c\"'>"), "a&lt;b&amp;c&quot;&apos;&gt;");
    }
}
