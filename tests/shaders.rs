//! Shader validation without an adapter: every env's composed module parses and validates
//! with naga, and the Rust structs the GPU reads (state, params, meta) have the WGSL
//! structs' size, field names, field kinds and offsets, read from naga's layouter. A layout
//! drift fails here, not in a training run.

use gpugym::envs::{Env, REGISTRY};
use gpugym::sim::gpu::words::{WordKind, to_words};
use naga::{ScalarKind, TypeInner};

fn module(name: &str) -> (String, naga::Module) {
    let src =
        gpugym::with_env!(name, E => gpugym::shaders::compose(E::WGSL, E::SCENE_SHAPES, E::OBS_MAX, &E::wgsl_consts()))
            .unwrap();
    let module = naga::front::wgsl::parse_str(&src).unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(&src)));
    naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::empty())
        .validate(&module)
        .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(&src)));
    (src, module)
}

/// (name, kind, offset) of every 32-bit scalar in WGSL struct `ty_name`, arrays flattened
/// as `field.i` (of structs: `field.i.inner`), and the struct's size.
fn flat(module: &naga::Module, ty_name: &str) -> (Vec<(String, WordKind, u32)>, u32) {
    let mut layouter = naga::proc::Layouter::default();
    layouter.update(module.to_ctx()).unwrap();
    let (handle, ty) = module
        .types
        .iter()
        .find(|(_, t)| t.name.as_deref() == Some(ty_name))
        .unwrap_or_else(|| panic!("no struct {ty_name}"));
    let TypeInner::Struct { members, .. } = &ty.inner else { panic!("{ty_name} is not a struct") };
    let kind = |inner: &TypeInner| match inner {
        TypeInner::Scalar(s) if s.width == 4 && s.kind == ScalarKind::Float => WordKind::F32,
        TypeInner::Scalar(s) if s.width == 4 && s.kind == ScalarKind::Uint => WordKind::U32,
        TypeInner::Scalar(s) if s.width == 4 && s.kind == ScalarKind::Sint => WordKind::I32,
        other => panic!(
            "{ty_name}: a shared struct may hold only 32-bit scalars, structs and arrays of them, found {other:?}"
        ),
    };
    let mut out = Vec::new();
    flatten(module, members, "", 0, &kind, &mut out);
    (out, layouter[handle].size)
}

/// The scalars of `members` at `base`, names prefixed by `prefix`; nested structs (a
/// track's arrays) flatten as `outer.inner`.
fn flatten(
    module: &naga::Module,
    members: &[naga::StructMember],
    prefix: &str,
    base: u32,
    kind: &dyn Fn(&TypeInner) -> WordKind,
    out: &mut Vec<(String, WordKind, u32)>,
) {
    for m in members {
        let name = format!("{prefix}{}", m.name.clone().unwrap());
        match &module.types[m.ty].inner {
            TypeInner::Array { base: elem, size: naga::ArraySize::Constant(n), stride } => {
                for i in 0..n.get() {
                    let at = base + m.offset + i * stride;
                    match &module.types[*elem].inner {
                        TypeInner::Struct { members: inner, .. } => {
                            flatten(module, inner, &format!("{name}.{i}."), at, kind, out)
                        }
                        inner => out.push((format!("{name}.{i}"), kind(inner), at)),
                    }
                }
            }
            TypeInner::Struct { members: inner, .. } => {
                flatten(module, inner, &format!("{name}."), base + m.offset, kind, out)
            }
            inner => out.push((name, kind(inner), base + m.offset)),
        }
    }
}

/// The Rust value's words must be the WGSL struct's scalars, in order, packed 4 bytes apart.
fn check<T: serde::Serialize>(env: &str, module: &naga::Module, ty_name: &str, value: &T, rust_size: usize) {
    let (wgsl, size) = flat(module, ty_name);
    let rust = to_words(value).unwrap();
    let rust: Vec<(String, WordKind, u32)> =
        rust.into_iter().enumerate().map(|(i, w)| (w.name, w.kind, 4 * i as u32)).collect();
    assert_eq!(wgsl, rust, "{env}: WGSL {ty_name} differs from the Rust struct (name, kind, offset)");
    assert_eq!(size as usize, rust_size, "{env}: WGSL {ty_name} is {size} bytes, Rust {rust_size}");
}

#[test]
fn every_env_shader_validates_and_matches_the_rust_layouts() {
    for info in REGISTRY.iter().filter(|i| i.gpu) {
        let (_, m) = module(info.name);
        gpugym::with_env!(info.name, E => {
            let p = <E as Env>::Params::default();
            let mut rng = gpugym::rng::Rng::new(1, 0);
            let s = E::reset(&mut rng, &p);
            check(info.name, &m, "State", &s, std::mem::size_of::<<E as Env>::State>());
            check(info.name, &m, "Params", &p, 4 * to_words(&p).unwrap().len());
        })
        .unwrap();
        check(
            info.name,
            &m,
            "Meta",
            &MetaWords::from(gpugym::sim::Meta::default()),
            std::mem::size_of::<gpugym::sim::Meta>(),
        );
    }
}

/// `Meta` through serde (the library type is plain Pod).
#[derive(serde::Serialize)]
struct MetaWords {
    episode: u32,
    t: u32,
    ep_return: f32,
    stack: u32,
}
impl From<gpugym::sim::Meta> for MetaWords {
    fn from(m: gpugym::sim::Meta) -> Self {
        Self { episode: m.episode, t: m.t, ep_return: m.ep_return, stack: m.stack }
    }
}

#[test]
fn a_layout_drift_is_caught() {
    // The checker itself must be able to fail: a struct with one field swapped.
    #[derive(serde::Serialize)]
    struct Swapped {
        x_dot: f32,
        x: f32,
        theta: f32,
        theta_dot: f32,
    }
    let (_, m) = module("cartpole");
    let r = std::panic::catch_unwind(|| {
        check("cartpole", &m, "State", &Swapped { x_dot: 0.0, x: 0.0, theta: 0.0, theta_dot: 0.0 }, 16)
    });
    assert!(r.is_err());
}

#[test]
fn a_tracks_gpu_words_are_its_point_count_and_padded_arrays() {
    // A user's track: the shader reads the count and the first `n` entries of each array.
    use gpugym::envs::track::{MAX_TRACK_POINTS, Track};
    let hexagon: Vec<[f32; 2]> = (0..6)
        .map(|k| {
            let a = k as f32 * std::f32::consts::TAU / 6.0;
            [10.0 * a.cos(), 10.0 * a.sin()]
        })
        .collect();
    let t = Track::new(None, 2.0, &hexagon).unwrap();
    let words = to_words(&t).unwrap();
    assert_eq!(words.len(), 2 + 6 * MAX_TRACK_POINTS);
    assert_eq!((words[0].name.as_str(), words[0].bits), ("n", 6));
    assert_eq!((words[2].name.as_str(), f32::from_bits(words[2].bits)), ("cx.0", 10.0));
    let cy6 = &words[2 + MAX_TRACK_POINTS + 6];
    assert_eq!((cy6.name.as_str(), cy6.bits), ("cy.6", 0), "padding");
}
