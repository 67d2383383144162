//! The site file: which sensors, where their scans are, how they are mounted, and optionally the
//! method's explicit tree of pairs and parameter overrides.
//!
//! ```toml
//! reference = "L1"           # optional: the world frame is this sensor's frame (default: the first)
//! [[sensor]]
//! name = "L1"
//! scan = "scans/l1.csv"      # any format read_scan reads; relative to the site file
//! height_m = 1.2             # optional: optical centre above the floor [m]
//! pitch_deg = 0.0            # optional: tilt about the sensor's y axis, positive nose down [deg]
//! topic = "/scan"            # optional: the ROS bag topic
//! index = 0                  # optional: which scan of a multi-scan file (0-based)
//! near = [0.0, 0.0, 90.0]    # optional: a rough pose (x m, y m, yaw deg) in any one frame all
//!                            #   sensors' `near` share, e.g. a floor plan's
//! near_radius_m = 1.0        # optional: how far off `near`'s position may be [m] (default 1.0)
//! near_turn_deg = 15.0       # optional: how far off its yaw may be [deg] (default 15)
//! [[sensor]]
//! name = "L2"
//! scan = "scans/l2.csv"
//! [[pair]]                   # optional: the explicit tree, followed in order
//! from = "L1"                # must already be placed (the reference or an earlier pair's `to`)
//! to = "L2"
//! [register]                 # optional: RegisterParams overrides, as `lidarmap config --defaults`
//! [map]                      # optional: MapParams overrides (cycle check, optimisation, outputs)
//! ```
//!
//! **Rough poses.** A pair of sensors that both have `near` is searched only where their rough
//! poses allow ([`pair_region`]); other pairs are searched everywhere.
//!
//! **Pitch sign.** `pitch_deg > 0` tilts the sensor's x axis down toward the floor (nose down), as
//! [`Mount`] and the ROS outputs take it: a forward beam of range d drops by d·sin φ.
//!
//! [`parse_site`] checks everything a run needs before any scan is read: unknown keys, types,
//! duplicate names, missing scan files, a reference or pair naming an unknown sensor, a pair
//! whose `from` is not placed yet or whose `to` is placed already, mountings and parameters out
//! of range. Every error is one line, `{file}:{line}: {key}: {reason}`, the line computed from the
//! TOML parser's byte spans.

use super::build::MapParams;
use crate::geometry::Pose2;
use crate::io::{read_scan, IoError, ReadOptions};
use crate::register::{Region, RegisterParams};
use crate::scan::{Mount, Scan};
use crate::ParamError;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use thiserror::Error;
use toml::Spanned;

/// Why a site file cannot be used.
#[derive(Debug, Error)]
pub enum SiteError {
    /// The file could not be read.
    #[error("{}: {source}", .path.display())]
    Io {
        /// The site file.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// Bad TOML, an unknown key or a wrong type.
    #[error("{}:{line}: {reason}", .path.display())]
    Parse {
        /// The site file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// What the TOML parser says, on one line (it names the key).
        reason: String,
    },
    /// A value that parses but makes no site: duplicates, missing files, unknown names, a pair
    /// out of order, a mounting out of range.
    #[error("{}:{line}: {key}: {reason}", .path.display())]
    Invalid {
        /// The site file.
        path: PathBuf,
        /// 1-based line of the offending value.
        line: usize,
        /// The key, e.g. `sensor[2].name` or `pair[0].from` (0-based indices).
        key: String,
        /// What is wrong.
        reason: String,
    },
    /// A `[register]` or `[map]` parameter out of range.
    #[error("{}{}: [{section}] {source}", .path.display(), line_suffix(*.line))]
    Param {
        /// The site file.
        path: PathBuf,
        /// 1-based line of the key, when it is written as `key = value` under its table header.
        line: Option<usize>,
        /// `register` or `map`.
        section: &'static str,
        /// Which parameter and why.
        source: ParamError,
    },
    /// The site has no `[[sensor]]`.
    #[error("{}: no [[sensor]] in the site file", .path.display())]
    NoSensors {
        /// The site file.
        path: PathBuf,
    },
}

fn line_suffix(line: Option<usize>) -> String {
    line.map(|l| format!(":{l}")).unwrap_or_default()
}

/// One sensor of the site.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorSpec {
    /// Unique name.
    pub name: String,
    /// Its scan file, resolved against the site file's folder.
    pub scan: PathBuf,
    /// Optical centre above the floor [m], when known (floor hits are then dropped).
    pub height_m: Option<f64>,
    /// Tilt about the sensor's y axis, positive nose down [rad].
    pub pitch_rad: f64,
    /// The ROS bag topic to read.
    pub topic: Option<String>,
    /// Which scan of a multi-scan file (0-based).
    pub index: Option<usize>,
    /// A rough pose in a frame every sensor's `near` shares (a floor plan's), and how far off it
    /// may be.
    pub near: Option<Region>,
}

/// Where B may be in A's frame given both sensors' rough poses: around `a.around⁻¹ ·
/// b.around`, as far as both radii plus what A's yaw error does over the distance between them,
/// turned as far as both turns together. `None` unless both have one.
pub fn pair_region(a: Option<Region>, b: Option<Region>) -> Option<Region> {
    let (ga, gb) = (a?, b?);
    let around = ga.around.inverse() * gb.around;
    let lever = around.translation().norm();
    let turn_a = ga.turn_deg.to_radians();
    Some(Region {
        around,
        radius_m: ga.radius_m + gb.radius_m + lever * 2.0 * (turn_a / 2.0).sin(),
        turn_deg: (ga.turn_deg + gb.turn_deg).min(Region::MAX_TURN_DEG),
    })
}

/// Default of a site file's `near_radius_m` [m] …
pub const NEAR_RADIUS_M: f64 = 1.0;
/// … and of its `near_turn_deg` [deg].
pub const NEAR_TURN_DEG: f64 = 15.0;

impl SensorSpec {
    /// A level sensor at unknown height reading all of `scan`.
    pub fn level(name: impl Into<String>, scan: impl Into<PathBuf>) -> SensorSpec {
        SensorSpec {
            name: name.into(),
            scan: scan.into(),
            height_m: None,
            pitch_rad: 0.0,
            topic: None,
            index: None,
            near: None,
        }
    }

    /// How the sensor is mounted.
    pub fn mount(&self) -> Mount {
        Mount {
            height_m: self.height_m,
            pitch_rad: self.pitch_rad,
        }
    }

    /// The options its scan is read with.
    pub fn read_options(&self) -> ReadOptions {
        ReadOptions {
            index: self.index,
            topic: self.topic.clone(),
            ..Default::default()
        }
    }
}

/// One pair of the explicit tree: `to` is placed from `from` (indices into [`Site::sensors`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TreePair {
    /// The sensor already placed.
    pub from: usize,
    /// The sensor it places.
    pub to: usize,
}

/// Every parameter of a map run: the `[register]` and `[map]` tables, and the layout of the
/// `config.toml` each output folder gets.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SiteParams {
    /// Pairwise registration.
    pub register: RegisterParams,
    /// Graph, optimisation and outputs.
    pub map: MapParams,
}

impl SiteParams {
    /// Checks every value's range.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.register.validate()?;
        self.map.validate()
    }

    /// The parameters as TOML, with a header saying where they come from.
    pub fn to_toml(&self) -> String {
        let body = toml::to_string(self)
            .expect("SiteParams serialises to TOML: numbers, strings and tables only");
        format!(
            "# lidarmap map: the parameters this run used. Paste into a site file to reuse them;\n\
             # `lidarmap config --defaults` explains every [register] key.\n\n{body}"
        )
    }
}

/// A parsed, checked site.
#[derive(Debug, Clone, PartialEq)]
pub struct Site {
    /// Every sensor, in file order.
    pub sensors: Vec<SensorSpec>,
    /// The sensor whose frame is the world frame.
    pub reference: usize,
    /// The explicit tree, in file order; empty: choose the pairs automatically.
    pub pairs: Vec<TreePair>,
    /// Parameter overrides.
    pub params: SiteParams,
}

impl Site {
    /// Reads every sensor's scan, in parallel.
    pub fn read_scans(&self) -> Result<Vec<Scan>, IoError> {
        self.sensors
            .par_iter()
            .map(|s| read_scan(&s.scan, &s.read_options()))
            .collect()
    }

    /// The site as a site file whose scan paths are relative to `dir` where they lie inside it.
    pub fn to_toml(&self, dir: &Path) -> String {
        let sensors = self
            .sensors
            .iter()
            .map(|s| OutSensor {
                name: s.name.clone(),
                scan: s
                    .scan
                    .strip_prefix(dir)
                    .unwrap_or(&s.scan)
                    .to_string_lossy()
                    .into_owned(),
                height_m: s.height_m,
                pitch_deg: (s.pitch_rad != 0.0).then(|| s.pitch_rad.to_degrees()),
                topic: s.topic.clone(),
                index: s.index,
                near: s
                    .near
                    .map(|g| [g.around.x, g.around.y, g.around.theta.to_degrees()]),
                near_radius_m: s.near.map(|g| g.radius_m),
                near_turn_deg: s.near.map(|g| g.turn_deg),
            })
            .collect();
        let name = |i: usize| self.sensors[i].name.clone();
        let out = OutSite {
            reference: name(self.reference),
            sensor: sensors,
            pair: self
                .pairs
                .iter()
                .map(|p| OutPair {
                    from: name(p.from),
                    to: name(p.to),
                })
                .collect(),
            register: (self.params.register != RegisterParams::default())
                .then(|| self.params.register.clone()),
            map: (self.params.map != MapParams::default()).then(|| self.params.map.clone()),
        };
        toml::to_string(&out).expect("a site serialises to TOML")
    }
}

/// Reads and checks a site file (see [`parse_site`]).
pub fn load_site(path: impl AsRef<Path>) -> Result<Site, SiteError> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|source| SiteError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_site(&text, path)
}

/// Parses and checks a site file's text; scan paths are resolved against `path`'s folder and
/// must exist (see the module docs).
pub fn parse_site(text: &str, path: &Path) -> Result<Site, SiteError> {
    let raw: RawSite = toml::from_str(text).map_err(|e| SiteError::Parse {
        path: path.to_path_buf(),
        line: e.span().map_or(1, |span| line_of(text, span.start)),
        reason: e.message().trim().lines().collect::<Vec<_>>().join("; "),
    })?;
    let checker = Checker { text, path };
    let dir = path.parent().unwrap_or(Path::new(""));
    let sensors = checker.sensors(&raw.sensor, dir)?;
    let reference = match &raw.reference {
        Some(r) => checker.find(&sensors, r, "reference")?,
        None => 0,
    };
    let pairs = checker.pairs(&sensors, &raw.pair, reference)?;
    checker.params(&raw.register, &raw.map)?;
    Ok(Site {
        sensors,
        reference,
        pairs,
        params: SiteParams {
            register: raw.register,
            map: raw.map,
        },
    })
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSite {
    reference: Option<Spanned<String>>,
    #[serde(default)]
    sensor: Vec<RawSensor>,
    #[serde(default)]
    pair: Vec<RawPair>,
    #[serde(default)]
    register: RegisterParams,
    #[serde(default)]
    map: MapParams,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSensor {
    name: Spanned<String>,
    scan: Spanned<String>,
    height_m: Option<Spanned<f64>>,
    pitch_deg: Option<Spanned<f64>>,
    topic: Option<String>,
    index: Option<usize>,
    near: Option<Spanned<Vec<f64>>>,
    near_radius_m: Option<Spanned<f64>>,
    near_turn_deg: Option<Spanned<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPair {
    from: Spanned<String>,
    to: Spanned<String>,
}

#[derive(Serialize)]
struct OutSite {
    reference: String,
    sensor: Vec<OutSensor>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pair: Vec<OutPair>,
    #[serde(skip_serializing_if = "Option::is_none")]
    register: Option<RegisterParams>,
    #[serde(skip_serializing_if = "Option::is_none")]
    map: Option<MapParams>,
}

#[derive(Serialize)]
struct OutSensor {
    name: String,
    scan: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    height_m: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pitch_deg: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    topic: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    index: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    near: Option<[f64; 3]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    near_radius_m: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    near_turn_deg: Option<f64>,
}

#[derive(Serialize)]
struct OutPair {
    from: String,
    to: String,
}

/// The checks after parsing, with the text for line numbers.
struct Checker<'a> {
    text: &'a str,
    path: &'a Path,
}

impl Checker<'_> {
    fn invalid<T>(&self, span_start: usize, key: String, reason: String) -> Result<T, SiteError> {
        Err(SiteError::Invalid {
            path: self.path.to_path_buf(),
            line: line_of(self.text, span_start),
            key,
            reason,
        })
    }

    /// Unique names, existing scan files, mountings in range.
    fn sensors(&self, raw: &[RawSensor], dir: &Path) -> Result<Vec<SensorSpec>, SiteError> {
        if raw.is_empty() {
            return Err(SiteError::NoSensors {
                path: self.path.to_path_buf(),
            });
        }
        let mut sensors: Vec<SensorSpec> = Vec::with_capacity(raw.len());
        for (i, s) in raw.iter().enumerate() {
            let name = s.name.get_ref();
            if name.trim().is_empty() {
                return self.invalid(s.name.span().start, key(i, "name"), "empty name".into());
            }
            if let Some(first) = raw[..i].iter().position(|o| o.name.get_ref() == name) {
                let first_line = line_of(self.text, raw[first].name.span().start);
                return self.invalid(
                    s.name.span().start,
                    key(i, "name"),
                    format!("duplicate sensor name `{name}` (first at line {first_line})"),
                );
            }
            let scan = dir.join(s.scan.get_ref());
            if !scan.is_file() {
                return self.invalid(
                    s.scan.span().start,
                    key(i, "scan"),
                    format!("scan file {} does not exist", scan.display()),
                );
            }
            let height_m = match &s.height_m {
                Some(h) => match Mount::check_height(*h.get_ref()) {
                    Ok(h) => Some(h),
                    Err(why) => return self.invalid(h.span().start, key(i, "height_m"), why),
                },
                None => None,
            };
            let pitch_rad = match &s.pitch_deg {
                Some(p) => match Mount::check_pitch_deg(*p.get_ref()) {
                    Ok(p) => p,
                    Err(why) => return self.invalid(p.span().start, key(i, "pitch_deg"), why),
                },
                None => 0.0,
            };
            let near = self.near(i, s)?;
            sensors.push(SensorSpec {
                name: name.clone(),
                scan,
                height_m,
                pitch_rad,
                topic: s.topic.clone(),
                index: s.index,
                near,
            });
        }
        Ok(sensors)
    }

    /// Sensor `i`'s rough pose: `near` three finite numbers, its radius and turn positive (at
    /// most [`Region::MAX_RADIUS_M`] and [`Region::MAX_TURN_DEG`]), neither without `near`.
    fn near(&self, i: usize, s: &RawSensor) -> Result<Option<Region>, SiteError> {
        let Some(near) = &s.near else {
            for (k, v) in [
                ("near_radius_m", &s.near_radius_m),
                ("near_turn_deg", &s.near_turn_deg),
            ] {
                if let Some(v) = v {
                    return self.invalid(v.span().start, key(i, k), "given without `near`".into());
                }
            }
            return Ok(None);
        };
        let &[x, y, yaw_deg] = near.get_ref().as_slice() else {
            return self.invalid(
                near.span().start,
                key(i, "near"),
                format!(
                    "{} numbers; expected [x m, y m, yaw deg]",
                    near.get_ref().len()
                ),
            );
        };
        if ![x, y, yaw_deg].iter().all(|v| v.is_finite()) {
            return self.invalid(near.span().start, key(i, "near"), "not finite".into());
        }
        let bounded = |v: &Option<Spanned<f64>>, name: &str, default: f64, max: f64| match v {
            Some(v) if !(*v.get_ref() > 0.0 && *v.get_ref() <= max) => self.invalid(
                v.span().start,
                key(i, name),
                format!("{} is not in (0, {max}]", v.get_ref()),
            ),
            Some(v) => Ok(*v.get_ref()),
            None => Ok(default),
        };
        Ok(Some(Region {
            around: Pose2::new(x, y, yaw_deg.to_radians()),
            radius_m: bounded(
                &s.near_radius_m,
                "near_radius_m",
                NEAR_RADIUS_M,
                Region::MAX_RADIUS_M,
            )?,
            turn_deg: bounded(
                &s.near_turn_deg,
                "near_turn_deg",
                NEAR_TURN_DEG,
                Region::MAX_TURN_DEG,
            )?,
        }))
    }

    /// The index of the sensor `name` names.
    fn find(
        &self,
        sensors: &[SensorSpec],
        name: &Spanned<String>,
        key: &str,
    ) -> Result<usize, SiteError> {
        match sensors.iter().position(|s| &s.name == name.get_ref()) {
            Some(i) => Ok(i),
            None => self.invalid(
                name.span().start,
                key.to_string(),
                format!("no [[sensor]] is named `{}`", name.get_ref()),
            ),
        }
    }

    /// Known names; each `from` placed already (the reference or an earlier `to`), each `to`
    /// not yet.
    fn pairs(
        &self,
        sensors: &[SensorSpec],
        raw: &[RawPair],
        reference: usize,
    ) -> Result<Vec<TreePair>, SiteError> {
        let mut placed = vec![false; sensors.len()];
        placed[reference] = true;
        let mut pairs = Vec::with_capacity(raw.len());
        for (k, p) in raw.iter().enumerate() {
            let from = self.find(sensors, &p.from, &format!("pair[{k}].from"))?;
            let to = self.find(sensors, &p.to, &format!("pair[{k}].to"))?;
            if !placed[from] {
                return self.invalid(
                    p.from.span().start,
                    format!("pair[{k}].from"),
                    format!(
                        "`{}` is not placed yet: a pair must start at the reference `{}` or at \
                         the `to` of an earlier pair",
                        p.from.get_ref(),
                        sensors[reference].name
                    ),
                );
            }
            if placed[to] {
                return self.invalid(
                    p.to.span().start,
                    format!("pair[{k}].to"),
                    format!(
                        "`{}` is placed already (the reference or an earlier pair's `to`): the \
                         pairs must form a tree",
                        p.to.get_ref()
                    ),
                );
            }
            placed[to] = true;
            pairs.push(TreePair { from, to });
        }
        Ok(pairs)
    }

    /// Parameter ranges, with the key's line where it can be found.
    fn params(&self, register: &RegisterParams, map: &MapParams) -> Result<(), SiteError> {
        let checks: [(&'static str, Result<(), ParamError>); 2] =
            [("register", register.validate()), ("map", map.validate())];
        for (section, result) in checks {
            if let Err(source) = result {
                return Err(SiteError::Param {
                    path: self.path.to_path_buf(),
                    line: line_of_key(self.text, &format!("{section}.{}", source.name)),
                    section,
                    source,
                });
            }
        }
        Ok(())
    }
}

fn key(i: usize, field: &str) -> String {
    format!("sensor[{i}].{field}")
}

/// The 1-based line of byte offset `offset` in `text`.
fn line_of(text: &str, offset: usize) -> usize {
    let end = offset.min(text.len());
    1 + text.as_bytes()[..end]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
}

/// The line assigning the dotted key `a.b.c` as `c = …` under a `[a.b]` header; `None` for other
/// layouts (inline tables, dotted keys).
fn line_of_key(text: &str, dotted: &str) -> Option<usize> {
    let (table, leaf) = dotted.rsplit_once('.')?;
    let mut current = String::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            current = name.trim().to_string();
        } else if current == table && line.split_once('=').is_some_and(|(k, _)| k.trim() == leaf) {
            return Some(i + 1);
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn key_lines_follow_table_headers() {
        let text = "[register.score]\nbeta = 2\n[map.cycles]\nchi2_threshold = 0\n";
        assert_eq!(line_of_key(text, "register.score.beta"), Some(2));
        assert_eq!(line_of_key(text, "map.cycles.chi2_threshold"), Some(4));
        assert_eq!(line_of_key(text, "map.optimize.step_tolerance"), None);
    }
}
