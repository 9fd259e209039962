//! tract vs torch on the committed vectors (regenerate with
//! `python python/train/scripts/make_test_vectors.py`), and the load/run error paths.

mod common;

use std::path::Path;

use common::{data_dir, observations, observations_in, Npy};
use us_infer::{InferError, Kind, Network, PolicyNetwork, QualityNetwork};

/// The brief's parity bound, raw output units.
const ABS_TOL: f32 = 1e-4;
/// f32 accumulations through a conv stack differ in their last bits; a relative bound keeps
/// the check meaningful for mm-scale actions, where 1e-4 absolute would be 10 % of a value.
const REL_TOL: f32 = 1e-4;

fn close(got: f32, want: f32) -> bool {
    (got - want).abs() <= ABS_TOL.min(1e-6 + REL_TOL * want.abs())
}

#[test]
fn policy_matches_torch() {
    let mut p = PolicyNetwork::from_dir(data_dir()).unwrap();
    let want = Npy::read("action.npy");
    assert_eq!(want.shape[1], 7);
    let want = want.f32();
    let obs = observations();
    assert!(obs.len() >= 3, "too few samples");
    let mut worst = 0.0f32;
    for (i, o) in obs.iter().enumerate() {
        let got = p.act(o).unwrap().to_array();
        for k in 0..7 {
            let (g, w) = (got[k] as f32, want[i * 7 + k]);
            worst = worst.max((g - w).abs());
            assert!(
                close(g, w),
                "sample {i} action[{k}]: tract {g:e}, torch {w:e}"
            );
        }
    }
    eprintln!("policy: max |tract - torch| = {worst:e}");
}

#[test]
fn quality_matches_torch() {
    let mut q = QualityNetwork::from_dir(data_dir()).unwrap();
    let want = Npy::read("quality.npy").f32();
    let mut distinct = Vec::new();
    for (i, o) in observations().iter().enumerate() {
        let got = q.score(o).unwrap();
        assert!((0.0..=1.0).contains(&got));
        assert!(
            close(got as f32, want[i]),
            "sample {i}: tract {got}, torch {}",
            want[i]
        );
        distinct.push(got);
    }
    // Different states must get different scores, or the check above compares constants.
    assert!(
        distinct.windows(2).any(|w| (w[0] - w[1]).abs() > 1e-6),
        "{distinct:?}"
    );
}

#[test]
fn repeated_steps_give_identical_outputs() {
    // Inputs are rewritten in place each step: a stale tensor would show up here.
    let mut p = PolicyNetwork::from_dir(data_dir()).unwrap();
    let obs = observations();
    let a0 = p.act(&obs[0]).unwrap();
    let a1 = p.act(&obs[1]).unwrap();
    assert_ne!(a0, a1);
    assert_eq!(p.act(&obs[0]).unwrap(), a0);
    assert_eq!(p.act(&obs[1]).unwrap(), a1);
}

#[test]
fn kind_comes_from_sidecar() {
    let d = data_dir();
    let n = Network::load(d.join("quality.onnx"), d.join("quality.json")).unwrap();
    assert_eq!(n.kind(), Kind::Quality);
    assert_eq!(n.sidecar().opset, 17);
}

fn err_string(r: Result<impl std::fmt::Debug, InferError>) -> (InferError, String) {
    let e = r.unwrap_err();
    let s = e.to_string();
    (e, s)
}

#[test]
fn missing_file_names_the_path() {
    let d = data_dir();
    let (e, s) = err_string(PolicyNetwork::load(
        d.join("nope.onnx"),
        d.join("policy.json"),
    ));
    assert!(
        matches!(
            e,
            InferError::Missing {
                what: "ONNX model",
                ..
            }
        ),
        "{s}"
    );
    assert!(s.contains("nope.onnx"), "{s}");
    let (e, s) = err_string(PolicyNetwork::load(
        d.join("policy.onnx"),
        d.join("nope.json"),
    ));
    assert!(
        matches!(
            e,
            InferError::Missing {
                what: "sidecar",
                ..
            }
        ),
        "{s}"
    );
    assert!(s.contains("nope.json"), "{s}");
}

/// Copies the committed policy into a temp dir, letting `edit` change the ONNX bytes and the
/// sidecar JSON; re-hashes the ONNX into the sidecar when `rehash`.
fn tampered(
    edit_onnx: impl FnOnce(&mut Vec<u8>),
    edit_json: impl FnOnce(&mut serde_json::Value),
    rehash: bool,
) -> (tempfile::TempDir, Result<PolicyNetwork, InferError>) {
    let d = data_dir();
    let tmp = tempfile::tempdir().unwrap();
    let mut onnx = std::fs::read(d.join("policy.onnx")).unwrap();
    edit_onnx(&mut onnx);
    let mut json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("policy.json")).unwrap()).unwrap();
    if rehash {
        json["onnx_sha256"] = us_infer::sha256_hex(&onnx).into();
    }
    edit_json(&mut json);
    let t = tmp.path();
    std::fs::write(t.join("policy.onnx"), &onnx).unwrap();
    std::fs::write(t.join("policy.json"), serde_json::to_string(&json).unwrap()).unwrap();
    let r = PolicyNetwork::from_dir(t);
    (tmp, r)
}

#[test]
fn truncated_onnx_is_a_model_error() {
    let (_t, r) = tampered(|b| b.truncate(b.len() / 2), |_| {}, true);
    let (e, s) = err_string(r);
    assert!(matches!(e, InferError::Model { .. }), "{s}");
    assert!(s.contains("policy.onnx"), "{s}");
}

#[test]
fn hash_mismatch_names_both_hashes() {
    let (_t, r) = tampered(|b| b.truncate(b.len() - 1), |_| {}, false);
    let (e, s) = err_string(r);
    let InferError::HashMismatch {
        expected, found, ..
    } = &e
    else {
        panic!("{s}")
    };
    assert_ne!(expected, found);
    assert!(
        s.contains(expected.as_str()) && s.contains(found.as_str()),
        "{s}"
    );
}

#[test]
fn wrong_input_shape_in_sidecar_is_named() {
    let (_t, r) = tampered(
        |_| {},
        |j| j["inputs"][2]["shape"] = serde_json::json!(["N", 3]),
        true,
    );
    let (e, s) = err_string(r);
    let InferError::Mismatch {
        tensor,
        property,
        expected,
        found,
        ..
    } = &e
    else {
        panic!("{s}")
    };
    assert_eq!((tensor.as_str(), *property), ("wrench", "shape"));
    assert_eq!((expected.as_str(), found.as_str()), ("[N, 6]", "[N, 3]"));
}

#[test]
fn sidecar_disagreeing_with_graph_dtype_is_named() {
    // The contract allows a uint8 image, but this graph's image input is float32.
    let (_t, r) = tampered(|_| {}, |j| j["inputs"][0]["dtype"] = "uint8".into(), true);
    let (e, s) = err_string(r);
    let InferError::Mismatch {
        tensor,
        property,
        source_of_truth,
        ..
    } = &e
    else {
        panic!("{s}")
    };
    assert_eq!((tensor.as_str(), *property), ("image", "dtype"));
    assert!(source_of_truth.starts_with("ONNX graph"), "{s}");
}

#[test]
fn sidecar_missing_field_is_named() {
    let (_t, r) = tampered(
        |_| {},
        |j| drop(j.as_object_mut().unwrap().remove("inputs")),
        true,
    );
    let (e, s) = err_string(r);
    assert!(matches!(e, InferError::Sidecar { .. }), "{s}");
    assert!(s.contains("missing field `inputs`"), "{s}");
}

#[test]
fn quality_sidecar_is_not_a_policy() {
    let d = data_dir();
    let (e, s) = err_string(PolicyNetwork::load(
        d.join("quality.onnx"),
        d.join("quality.json"),
    ));
    assert!(
        matches!(
            e,
            InferError::Mismatch {
                property: "kind",
                ..
            }
        ),
        "{s}"
    );
}

fn nan_dir() -> std::path::PathBuf {
    data_dir().join("nan")
}

#[test]
fn nan_output_is_non_finite_error() {
    let obs = &observations()[1];
    let mut p = PolicyNetwork::from_dir(nan_dir()).unwrap();
    let (e, s) = err_string(p.act(obs));
    let InferError::NonFinite { tensor, values } = &e else {
        panic!("{s}")
    };
    assert_eq!(*tensor, "action");
    assert!(values[0].is_nan() && values.len() == 7, "{values:?}");
    let mut q = QualityNetwork::from_dir(nan_dir()).unwrap();
    let r = q.score(obs);
    assert!(
        matches!(
            r,
            Err(InferError::NonFinite {
                tensor: "quality",
                ..
            })
        ),
        "{r:?}"
    );
    // A healthy network after a failed step on another one still works: errors leave no state.
    let mut good = PolicyNetwork::from_dir(data_dir()).unwrap();
    assert!(good.act(obs).unwrap().is_finite());
}

#[test]
fn bad_observations_are_rejected_before_running() {
    let mut p = PolicyNetwork::from_dir(data_dir()).unwrap();
    let base = observations()[1].clone();
    let mut o = base.clone();
    o.wrench[2] = f64::NAN;
    assert!(matches!(
        p.act(&o),
        Err(InferError::InvalidInput {
            field: "wrench",
            ..
        })
    ));
    let mut o = base.clone();
    o.orientation = [
        -o.orientation[0],
        -o.orientation[1],
        -o.orientation[2],
        -o.orientation[3],
    ];
    let s = p.act(&o).unwrap_err().to_string();
    assert!(s.contains("w >= 0"), "{s}");
    let mut o = base.clone();
    o.image.truncate(100);
    let s = p.act(&o).unwrap_err().to_string();
    assert!(s.contains("50176"), "{s}");
    // And the network still works after the rejections.
    assert!(p.act(&base).unwrap().is_finite());
}

#[test]
fn committed_vectors_stay_small() {
    let total: u64 = walk(&data_dir());
    assert!(
        total < 3_000_000,
        "tests/data/infer is {total} bytes: keep it under 3 MB"
    );
}

fn walk(p: &Path) -> u64 {
    std::fs::read_dir(p)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            if e.file_type().unwrap().is_dir() {
                walk(&e.path())
            } else {
                e.metadata().unwrap().len()
            }
        })
        .sum()
}

#[test]
fn uint8_image_graph_matches_torch() {
    let d = data_dir().join("u8");
    let mut p = PolicyNetwork::from_dir(&d).unwrap();
    assert_eq!(
        p.network().sidecar().image_dtype(),
        Some(us_infer::Dtype::U8)
    );
    let want = Npy::read("u8/action.npy").f32();
    for (i, o) in observations().iter().enumerate() {
        let got = p.act(o).unwrap().to_array();
        for k in 0..7 {
            let (g, w) = (got[k] as f32, want[i * 7 + k]);
            assert!(
                close(g, w),
                "sample {i} action[{k}]: tract {g:e}, torch {w:e}"
            );
        }
    }
}

/// A policy with memory, stepped through the committed scan from reset: every action matches
/// torch's `memory_step` on the same scan, the memory changes the action (a fresh policy acts
/// otherwise on the same observation), and reset starts the scan over exactly.
#[test]
fn memory_policy_matches_torch_over_a_scan() {
    memory_scan_matches_torch("memory", "memory", 4);
}

/// The same for a memory that also carries the scan's start pose and its best view (a frozen
/// quality network inside the graph scores every frame; the best score and where it was seen
/// are state).
#[test]
fn best_view_memory_policy_matches_torch_over_a_scan() {
    memory_scan_matches_torch("memory_best", "memory_best", 8);
}

/// The same for an ensemble of two memory policies exported as one graph (the mean action;
/// each member's state, 4 and 6 tensors, carried under its own prefix): the runtime runs it
/// as it runs one policy.
#[test]
fn ensemble_of_memory_policies_matches_torch_over_a_scan() {
    memory_scan_matches_torch("memory_ensemble", "memory", 10);
    let dir = data_dir().join("memory_ensemble");
    let p = PolicyNetwork::from_dir(&dir).unwrap();
    let state = &p.network().sidecar().state;
    assert_eq!(state[0].input, "m0_memory_images");
    assert_eq!(state[9].output, "m1_memory_start_orientation_next");
}

/// `name`'s policy stepped through the scan of `scan` (its observations) from reset.
fn memory_scan_matches_torch(name: &str, scan: &str, state_tensors: usize) {
    let dir = data_dir().join(name);
    let mut p = PolicyNetwork::from_dir(&dir).unwrap();
    assert!(p.is_stateful());
    assert_eq!(p.network().sidecar().state.len(), state_tensors);
    let obs = observations_in(scan);
    let want = Npy::read(&format!("{name}/action.npy")).f32();
    assert!(obs.len() >= 4, "the scan must run past the lag (2)");
    let mut got = Vec::new();
    for (t, o) in obs.iter().enumerate() {
        let a = p.act(o).unwrap().to_array();
        for k in 0..7 {
            let (g, w) = (a[k] as f32, want[t * 7 + k]);
            assert!(
                close(g, w),
                "step {t} action[{k}]: tract {g:e}, torch {w:e}"
            );
        }
        got.push(a);
    }
    let mut fresh = PolicyNetwork::from_dir(&dir).unwrap();
    let last = obs.len() - 1;
    let a_fresh = fresh.act(&obs[last]).unwrap().to_array();
    let gap = (0..7)
        .map(|k| (a_fresh[k] - got[last][k]).abs())
        .fold(0.0, f64::max);
    assert!(
        gap > 1e-6,
        "the memory does not change the action (|diff| {gap:e})"
    );
    p.reset().unwrap();
    assert_eq!(
        p.act(&obs[0]).unwrap().to_array(),
        got[0],
        "reset did not empty the memory"
    );
}

/// A stateless policy has no memory to carry; reset is a no-op there.
#[test]
fn stateless_policy_ignores_reset() {
    let mut p = PolicyNetwork::from_dir(data_dir()).unwrap();
    assert!(!p.is_stateful());
    let obs = observations();
    let a = p.act(&obs[1]).unwrap();
    p.reset().unwrap();
    assert_eq!(p.act(&obs[1]).unwrap(), a);
}

/// A sidecar whose state does not match the graph's outputs is refused, naming the tensor.
#[test]
fn memory_sidecar_state_mismatch_is_named() {
    let t = tempfile::tempdir().unwrap();
    let src = data_dir().join("memory");
    std::fs::copy(src.join("policy.onnx"), t.path().join("policy.onnx")).unwrap();
    let text = std::fs::read_to_string(src.join("policy.json")).unwrap();
    let bad = text.replace("\"memory_steps_next\"", "\"memory_count_next\"");
    assert_ne!(bad, text);
    std::fs::write(t.path().join("policy.json"), bad).unwrap();
    let (e, s) = err_string(PolicyNetwork::from_dir(t.path()));
    assert!(matches!(e, InferError::Mismatch { .. }), "{s}");
    assert!(
        s.contains("memory_count_next") || s.contains("memory_steps_next"),
        "{s}"
    );
}
