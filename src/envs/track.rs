//! Closed race tracks for `racecar`: a centre line and a width, checked once on the host,
//! with the geometry the step needs (the road's two edges and the checkpoint gates)
//! computed here, so the CPU reference and the shader read the same numbers.
//!
//! A track is given in a params table as a built-in name (`"train"`, `"test"`: the files in
//! `configs/tracks/`), a path to a TOML file holding `width` and `points` (relative to the
//! working directory), or that table inline. The points are the closed centre line in world
//! units, driven in their order; a last point equal to the first is dropped.
//!
//! Edges: at each centre point the road's left and right edge points lie along the bisector
//! of the two normals, `width / 2 / cos(turn / 2)` away (mitred joins), so consecutive
//! quads `(left_i, right_i, right_i+1, left_i+1)` tile the road exactly. Gate `i` is the
//! segment `left_i - right_i`.

use crate::error::{Error, Result};
use serde::de::{self, Deserializer, MapAccess, Visitor};
use serde::ser::{SerializeStruct, SerializeTuple, Serializer};
use serde::{Deserialize, Serialize};
use std::fmt;

/// Most centre points a track may have (the shader's arrays).
pub const MAX_TRACK_POINTS: usize = 128;

/// The built-in tracks, by name.
pub const BUILTIN: &[(&str, &str)] = &[
    ("train", include_str!("../../configs/tracks/train.toml")),
    ("test", include_str!("../../configs/tracks/test.toml")),
];

/// The file form of a track (and its inline form in a params table).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrackFile {
    pub width: f32,
    pub points: Vec<[f32; 2]>,
}

/// A checked track with its derived geometry.
#[derive(Clone, Debug, PartialEq)]
pub struct Track {
    /// The built-in name it came from, if any (how it serialises for people).
    pub name: Option<String>,
    pub width: f32,
    pub center: Vec<[f32; 2]>,
    pub left: Vec<[f32; 2]>,
    pub right: Vec<[f32; 2]>,
}

fn sub(a: [f32; 2], b: [f32; 2]) -> [f32; 2] {
    [a[0] - b[0], a[1] - b[1]]
}
fn cross(a: [f32; 2], b: [f32; 2]) -> f32 {
    a[0] * b[1] - a[1] * b[0]
}
fn unit(a: [f32; 2]) -> [f32; 2] {
    let l = crate::math::length(a[0], a[1]);
    [a[0] / l, a[1] / l]
}

/// Do segments `a0-a1` and `b0-b1` cross or touch (in f64, once on the host)?
fn segments_meet(a0: [f32; 2], a1: [f32; 2], b0: [f32; 2], b1: [f32; 2]) -> bool {
    let p = |v: [f32; 2]| [v[0] as f64, v[1] as f64];
    let (a0, a1, b0, b1) = (p(a0), p(a1), p(b0), p(b1));
    let orient = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
    let (d1, d2) = (orient(b0, b1, a0), orient(b0, b1, a1));
    let (d3, d4) = (orient(a0, a1, b0), orient(a0, a1, b1));
    if d1 == 0.0 && d2 == 0.0 {
        // Collinear: they meet where their extents overlap on both axes.
        let overlap = |k: usize| a0[k].min(a1[k]).max(b0[k].min(b1[k])) <= a0[k].max(a1[k]).min(b0[k].max(b1[k]));
        return overlap(0) && overlap(1);
    }
    d1 * d2 <= 0.0 && d3 * d4 <= 0.0
}

impl Track {
    /// Check a centre line and width and build the edges; the error says what is wrong
    /// (the caller names the file).
    pub fn new(name: Option<String>, width: f32, points: &[[f32; 2]]) -> std::result::Result<Self, String> {
        if !(width.is_finite() && width > 0.0) {
            return Err(format!("width = {width}; expected a finite value > 0"));
        }
        let mut pts = points.to_vec();
        if pts.len() > 1 && pts.first() == pts.last() {
            pts.pop();
        }
        let n = pts.len();
        if n < 3 {
            return Err(format!("{n} points; a closed centre line needs at least 3"));
        }
        if n > MAX_TRACK_POINTS {
            return Err(format!("{n} points; at most {MAX_TRACK_POINTS}"));
        }
        if let Some(i) = pts.iter().position(|p| !(p[0].is_finite() && p[1].is_finite())) {
            return Err(format!("point {i} is {:?}; expected finite coordinates", pts[i]));
        }
        for i in 0..n {
            let j = (i + 1) % n;
            let d = sub(pts[j], pts[i]);
            if crate::math::length(d[0], d[1]) < 1e-3 {
                return Err(format!("points {i} and {j} coincide"));
            }
        }
        let half = 0.5 * width;
        let (mut left, mut right) = (Vec::with_capacity(n), Vec::with_capacity(n));
        for i in 0..n {
            let (prev, next) = (pts[(i + n - 1) % n], pts[(i + 1) % n]);
            let (d0, d1) = (unit(sub(pts[i], prev)), unit(sub(next, pts[i])));
            let cos_turn = d0[0] * d1[0] + d0[1] * d1[1];
            if cos_turn <= 0.0 {
                let turn = crate::math::degrees(crate::math::atan2(cross(d0, d1), cos_turn)).abs();
                return Err(format!("the centre line turns {turn:.0} degrees at point {i}; expected less than 90"));
            }
            // Left normals of the two segments; the mitre point lies along their bisector.
            let m = unit([-d0[1] - d1[1], d0[0] + d1[0]]);
            let s = half / (m[0] * -d0[1] + m[1] * d0[0]);
            let c = pts[i];
            left.push([c[0] + s * m[0], c[1] + s * m[1]]);
            right.push([c[0] - s * m[0], c[1] - s * m[1]]);
        }
        // Each edge segment must run the way its centre segment does: a bend too sharp for the
        // width turns its inner edge backwards.
        for i in 0..n {
            let j = (i + 1) % n;
            let c = sub(pts[j], pts[i]);
            for (side, e) in [("left", &left), ("right", &right)] {
                let d = sub(e[j], e[i]);
                if d[0] * c[0] + d[1] * c[1] <= 0.0 {
                    return Err(format!(
                        "the road's {side} edge runs backwards at segment {i}-{j}: a bend too sharp for width {width}"
                    ));
                }
            }
        }
        // Non-adjacent centre segments must not meet.
        for i in 0..n {
            for j in i + 2..n {
                if i == 0 && j == n - 1 {
                    continue;
                }
                if segments_meet(pts[i], pts[(i + 1) % n], pts[j], pts[(j + 1) % n]) {
                    return Err(format!(
                        "the centre line crosses itself (segments {i}-{} and {j}-{})",
                        i + 1,
                        (j + 1) % n
                    ));
                }
            }
        }
        // The road's edges must not meet each other or themselves: a bend too sharp for the
        // width folds its inner edge; two parts of the track too close overlap.
        let edges: Vec<(&str, usize, [f32; 2], [f32; 2])> = (0..n)
            .map(|i| ("left", i, left[i], left[(i + 1) % n]))
            .chain((0..n).map(|i| ("right", i, right[i], right[(i + 1) % n])))
            .collect();
        for (a, ea) in edges.iter().enumerate() {
            for eb in &edges[a + 1..] {
                let same = ea.0 == eb.0;
                if same && (eb.1 == ea.1 + 1 || (ea.1 == 0 && eb.1 == n - 1)) {
                    continue;
                }
                if segments_meet(ea.2, ea.3, eb.2, eb.3) {
                    return Err(format!(
                        "the road's edges overlap ({} edge at segment {} and {} edge at segment {}): \
                         a bend too sharp or parts too close for width {width}",
                        ea.0, ea.1, eb.0, eb.1
                    ));
                }
            }
        }
        Ok(Track { name, width, center: pts, left, right })
    }

    /// A built-in track by name.
    pub fn builtin(name: &str) -> Option<Self> {
        let (_, text) = BUILTIN.iter().find(|(n, _)| *n == name)?;
        let f: TrackFile = toml::from_str(text).expect("a built-in track parses");
        Some(Track::new(Some(name.to_string()), f.width, &f.points).expect("a built-in track is valid"))
    }

    /// A track from a TOML file; every error names the file.
    pub fn load(path: &str) -> Result<Self> {
        let bad = |m: String| Error::invalid("track", format!("track file `{path}`: {m}"));
        let text = std::fs::read_to_string(path).map_err(|e| bad(format!("cannot be read: {e}")))?;
        let f: TrackFile = toml::from_str(&text).map_err(|e| bad(e.message().to_string()))?;
        Track::new(None, f.width, &f.points).map_err(bad)
    }

    /// Centre points (= gates).
    pub fn len(&self) -> usize {
        self.center.len()
    }

    pub fn is_empty(&self) -> bool {
        self.center.is_empty()
    }

    /// Length of the closed centre line.
    pub fn length(&self) -> f32 {
        let n = self.len();
        (0..n)
            .map(|i| {
                let d = sub(self.center[(i + 1) % n], self.center[i]);
                crate::math::length(d[0], d[1])
            })
            .sum()
    }
}

impl Default for Track {
    fn default() -> Self {
        Track::builtin("train").expect("the train track is built in")
    }
}

/// Fixed-size arrays padded with zeros, for the GPU words.
struct Padded<'a>(&'a [[f32; 2]], usize);
impl Serialize for Padded<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        let mut t = s.serialize_tuple(MAX_TRACK_POINTS)?;
        for k in 0..MAX_TRACK_POINTS {
            t.serialize_element(&self.0.get(k).map_or(0.0, |p| p[self.1]))?;
        }
        t.end()
    }
}

/// For people (config files, `gpugym envs`, the Python package): a built-in's name, or the
/// inline table. For the GPU (a serializer that is not human-readable): the point count and
/// fixed arrays of the centre line and the edges, `shaders/envs/racecar.wgsl` `Track`.
impl Serialize for Track {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        if s.is_human_readable() {
            return match &self.name {
                Some(name) => s.serialize_str(name),
                None => TrackFile { width: self.width, points: self.center.clone() }.serialize(s),
            };
        }
        let mut t = s.serialize_struct("Track", 8)?;
        t.serialize_field("n", &(self.len() as u32))?;
        t.serialize_field("width", &self.width)?;
        t.serialize_field("cx", &Padded(&self.center, 0))?;
        t.serialize_field("cy", &Padded(&self.center, 1))?;
        t.serialize_field("lx", &Padded(&self.left, 0))?;
        t.serialize_field("ly", &Padded(&self.left, 1))?;
        t.serialize_field("rx", &Padded(&self.right, 0))?;
        t.serialize_field("ry", &Padded(&self.right, 1))?;
        t.end()
    }
}

impl<'de> Deserialize<'de> for Track {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Track;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("\"train\", \"test\", a track file's path, or a table with `width` and `points`")
            }
            fn visit_str<E: de::Error>(self, v: &str) -> std::result::Result<Track, E> {
                match Track::builtin(v) {
                    Some(t) => Ok(t),
                    None if v.ends_with(".toml") || std::path::Path::new(v).exists() => {
                        Track::load(v).map_err(|e| E::custom(e.to_string()))
                    }
                    None => Err(E::custom(format!(
                        "track `{v}`: expected \"train\", \"test\" or the path of a track file (.toml)"
                    ))),
                }
            }
            fn visit_map<A: MapAccess<'de>>(self, m: A) -> std::result::Result<Track, A::Error> {
                let f = TrackFile::deserialize(de::value::MapAccessDeserializer::new(m))?;
                Track::new(None, f.width, &f.points).map_err(|e| de::Error::custom(format!("inline track: {e}")))
            }
        }
        d.deserialize_any(V)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A regular hexagon of radius `r`, counter-clockwise from `(r, 0)`: 60-degree turns.
    fn hexagon(r: f32) -> Vec<[f32; 2]> {
        (0..6)
            .map(|k| {
                let a = k as f32 * std::f32::consts::TAU / 6.0;
                [r * a.cos(), r * a.sin()]
            })
            .collect()
    }

    #[test]
    fn built_in_tracks_are_valid_and_mitred() {
        for (name, _) in BUILTIN {
            let t = Track::builtin(name).unwrap();
            assert_eq!(t.len(), 48, "{name}");
            assert!(t.length() > 1500.0, "{name}: {}", t.length());
            // Every gate is at least the width wide and centred on its point.
            for i in 0..t.len() {
                let g = sub(t.left[i], t.right[i]);
                assert!(crate::math::length(g[0], g[1]) >= t.width - 1e-3);
                let mid = [(t.left[i][0] + t.right[i][0]) / 2.0, (t.left[i][1] + t.right[i][1]) / 2.0];
                assert!((mid[0] - t.center[i][0]).abs() < 1e-3 && (mid[1] - t.center[i][1]).abs() < 1e-3);
            }
        }
        // A hexagon's corner: the edge points lie on the bisector, half / cos 30 away (the
        // left edge inside, driving counter-clockwise).
        let t = Track::new(None, 2.0, &hexagon(10.0)).unwrap();
        let m = 1.0 / (std::f32::consts::PI / 6.0).cos();
        assert!((t.left[0][0] - (10.0 - m)).abs() < 1e-5 && t.left[0][1].abs() < 1e-5, "{:?}", t.left[0]);
        assert!((t.right[0][0] - (10.0 + m)).abs() < 1e-5 && t.right[0][1].abs() < 1e-5, "{:?}", t.right[0]);
    }

    #[test]
    fn bad_tracks_say_what_is_wrong() {
        let err = |w: f32, p: &[[f32; 2]]| Track::new(None, w, p).unwrap_err();
        assert!(err(0.0, &hexagon(10.0)).contains("width = 0"));
        assert!(err(-1.0, &hexagon(10.0)).contains("width"));
        assert!(err(1.0, &[[0.0, 0.0], [1.0, 0.0]]).contains("2 points"));
        // A closing point equal to the first is dropped, not counted.
        let mut closed = hexagon(10.0);
        closed.push(closed[0]);
        assert_eq!(Track::new(None, 2.0, &closed).unwrap().len(), 6);
        assert!(err(1.0, &[[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [0.0, 1.0]]).contains("coincide"));
        assert!(err(1.0, &[[0.0, 0.0], [f32::NAN, 0.0], [1.0, 1.0]]).contains("point 1"));
        // A figure eight (Gerono's lemniscate, gentle turns) crosses itself.
        let eight: Vec<[f32; 2]> = (0..32)
            .map(|i| {
                let t = (i as f32 + 0.5) * std::f32::consts::TAU / 32.0;
                [100.0 * t.cos(), 100.0 * t.sin() * t.cos()]
            })
            .collect();
        assert!(err(1.0, &eight).contains("crosses itself (segments"), "{}", err(1.0, &eight));
        // A hairpin turns too far at one point.
        assert!(err(1.0, &[[0.0, 0.0], [10.0, 0.0], [0.0, 1.0]]).contains("degrees at point"));
        // A road too wide for its hexagon turns its inner edge backwards; two parts of a
        // track too close for the width overlap.
        assert!(err(18.0, &hexagon(10.0)).contains("left edge runs backwards"));
        // A stadium: two straights 20 apart joined by half circles of 6 points.
        let half = |cx: f32, from: f32| {
            (0..6).map(move |k| {
                let a = (from + 30.0 * k as f32).to_radians();
                [cx + 10.0 * a.cos(), 10.0 + 10.0 * a.sin()]
            })
        };
        let hairpin: Vec<[f32; 2]> = half(200.0, -90.0).chain(half(0.0, 90.0)).collect();
        Track::new(None, 4.0, &hairpin).unwrap();
        assert!(err(24.0, &hairpin).contains("edges overlap") || err(24.0, &hairpin).contains("backwards"));
        let many: Vec<[f32; 2]> = (0..200)
            .map(|i| {
                let a = i as f32 * std::f32::consts::TAU / 200.0;
                [100.0 * a.cos(), 100.0 * a.sin()]
            })
            .collect();
        assert!(err(1.0, &many).contains("at most 128"));
    }

    #[test]
    fn serialises_by_name_or_inline_for_people() {
        let t = Track::builtin("test").unwrap();
        assert_eq!(toml::Value::try_from(&t).unwrap(), toml::Value::String("test".into()));
        let inline = Track::new(None, 2.0, &hexagon(10.0)).unwrap();
        let v = toml::Value::try_from(&inline).unwrap();
        let back: Track = v.try_into().unwrap();
        assert_eq!(back, inline);
    }
}
