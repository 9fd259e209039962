//! Loading a checked ONNX graph into tract and running one observation through it.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use sha2::{Digest, Sha256};
use tract_onnx::prelude::*;
use tract_onnx::tract_hir::infer::{Factoid, GenericFactoid};
use us_core::{Action, Observation, IMAGE_SIZE};

use crate::error::{InferError, Result};
use crate::recycle::{recycling, release_pool};
use crate::sidecar::{shape_string, Dim, Dtype, Kind, Sidecar};

/// Pixels of one image.
const PIXELS: usize = IMAGE_SIZE * IMAGE_SIZE;
/// Largest allowed deviation of the orientation's norm from 1: the boundary convention is a
/// unit quaternion; f64 renormalisation keeps real observations within ~1e-15.
const UNIT_NORM_TOLERANCE: f64 = 1e-3;

type Plan = Arc<TypedRunnableModel>;

/// One exported network (policy or quality), checked against its sidecar, ready to run
/// single observations (batch 1) on the calling thread.
#[derive(Debug)]
pub struct Network {
    kind: Kind,
    onnx_path: PathBuf,
    sidecar: Sidecar,
    image_dtype: Dtype,
    state: TypedSimpleState,
    // Inputs live across steps: each step writes into them in place (no allocation) and hands
    // tract a reference-counted clone.
    image: Arc<Tensor>,
    orientation: Arc<Tensor>,
    wrench: Arc<Tensor>,
    // A policy with memory: the probe position input and the state tensors it carries from
    // step to step, in the sidecar's `state` order (empty for a stateless graph).
    position: Arc<Tensor>,
    memory: Vec<Arc<Tensor>>,
    output: [f64; 7],
    // The quality graph was cut before its Sigmoid (see `build_plan`): `output` is a logit
    // until `step_raw` applies the sigmoid.
    logit_output: bool,
}

fn read(what: &'static str, path: &Path) -> Result<Vec<u8>> {
    if !path.is_file() {
        return Err(InferError::Missing {
            what,
            path: path.to_path_buf(),
        });
    }
    std::fs::read(path).map_err(|source| InferError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Lower-case hex SHA-256 of `bytes`.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

fn dtype_of(dt: DatumType) -> Option<Dtype> {
    match dt {
        DatumType::F32 => Some(Dtype::F32),
        DatumType::U8 => Some(Dtype::U8),
        DatumType::F64 => Some(Dtype::F64),
        _ => None,
    }
}

fn datum(dt: Dtype) -> DatumType {
    match dt {
        Dtype::F32 => DatumType::F32,
        Dtype::U8 => DatumType::U8,
        Dtype::F64 => DatumType::F64,
    }
}

fn dims_of(fact: &InferenceFact) -> Vec<Dim> {
    fact.shape
        .dims()
        .map(|d| match d {
            GenericFactoid::Only(d) => match d.to_i64() {
                Ok(n) if n >= 0 => Dim::Fixed(n as u64),
                _ => Dim::Symbol(d.to_string()),
            },
            GenericFactoid::Any => Dim::Symbol("?".into()),
        })
        .collect()
}

fn dtype_string(fact: &InferenceFact) -> String {
    match fact.datum_type.concretize() {
        Some(dt) => dtype_of(dt).map_or_else(|| format!("{dt:?}"), |d| d.as_str().to_string()),
        None => "unknown".into(),
    }
}

fn mismatch(src: &str, tensor: &str, property: &'static str, e: String, f: String) -> InferError {
    InferError::Mismatch {
        source_of_truth: src.to_string(),
        tensor: tensor.to_string(),
        property,
        expected: e,
        found: f,
    }
}

/// Checks the parsed (untyped) ONNX graph's inputs and output against the sidecar.
fn check_graph(model: &InferenceModel, sidecar: &Sidecar, path: &Path) -> Result<()> {
    let src = format!("ONNX graph {}", path.display());
    let terr = |e: TractError| InferError::Model {
        path: path.to_path_buf(),
        msg: format!("{e:#}"),
    };
    let inputs = model.input_outlets().map_err(terr)?;
    if inputs.len() != sidecar.inputs.len() {
        let names: Vec<&str> = inputs
            .iter()
            .map(|o| model.node(o.node).name.as_str())
            .collect();
        return Err(mismatch(
            &src,
            "<inputs>",
            "count",
            format!("{} (sidecar)", sidecar.inputs.len()),
            format!("{} {names:?}", inputs.len()),
        ));
    }
    for (i, (outlet, spec)) in inputs.iter().zip(&sidecar.inputs).enumerate() {
        let name = &model.node(outlet.node).name;
        if *name != spec.name {
            return Err(mismatch(
                &src,
                &spec.name,
                "name",
                format!("{:?} at input {i}", spec.name),
                format!("{name:?}"),
            ));
        }
        let fact = model.input_fact(i).map_err(terr)?;
        let dims = dims_of(fact);
        let same = !fact.shape.is_open()
            && dims.len() == spec.shape.len()
            && dims.iter().zip(&spec.shape).all(|(g, w)| match (g, w) {
                (Dim::Fixed(a), Dim::Fixed(b)) => a == b,
                (Dim::Symbol(_), Dim::Symbol(_)) => true,
                _ => false,
            });
        if !same {
            return Err(mismatch(
                &src,
                name,
                "shape",
                shape_string(&spec.shape),
                shape_string(&dims),
            ));
        }
        let found = dtype_string(fact);
        if found != spec.dtype {
            return Err(mismatch(&src, name, "dtype", spec.dtype.clone(), found));
        }
    }
    let outputs = model.output_outlets().map_err(terr)?;
    if outputs.len() != sidecar.outputs.len() {
        return Err(mismatch(
            &src,
            "<outputs>",
            "count",
            format!("{} (sidecar)", sidecar.outputs.len()),
            outputs.len().to_string(),
        ));
    }
    for (out, want) in outputs.iter().zip(&sidecar.outputs) {
        let label = model
            .outlet_label(*out)
            .unwrap_or(&model.node(out.node).name);
        if label != want.name {
            return Err(mismatch(
                &src,
                &want.name,
                "name",
                format!("{:?}", want.name),
                format!("{label:?}"),
            ));
        }
    }
    Ok(())
}

/// The batch-1 shape of a sidecar shape (`N` -> 1); `None` if another dimension is symbolic.
fn batch_one(shape: &[Dim]) -> Option<Vec<usize>> {
    shape
        .iter()
        .enumerate()
        .map(|(i, d)| match d {
            Dim::Symbol(_) if i == 0 => Some(1),
            Dim::Fixed(n) => usize::try_from(*n).ok(),
            Dim::Symbol(_) => None,
        })
        .collect()
}

impl Network {
    /// Loads `onnx_path` with its sidecar, whatever kind the sidecar declares.
    pub fn load(onnx_path: impl AsRef<Path>, sidecar_path: impl AsRef<Path>) -> Result<Network> {
        Self::load_inner(onnx_path.as_ref(), sidecar_path.as_ref(), None)
    }

    /// Loads a network that must be of `kind`.
    pub fn load_kind(
        onnx_path: impl AsRef<Path>,
        sidecar_path: impl AsRef<Path>,
        kind: Kind,
    ) -> Result<Network> {
        Self::load_inner(onnx_path.as_ref(), sidecar_path.as_ref(), Some(kind))
    }

    fn load_inner(onnx_path: &Path, sidecar_path: &Path, want: Option<Kind>) -> Result<Network> {
        let onnx_bytes = read("ONNX model", onnx_path)?;
        let text = read("sidecar", sidecar_path)?;
        let side_err = |msg: String| InferError::Sidecar {
            path: sidecar_path.to_path_buf(),
            msg,
        };
        let text = String::from_utf8(text).map_err(|e| side_err(format!("not UTF-8 text: {e}")))?;
        let sidecar = Sidecar::parse(&text).map_err(side_err)?;
        let kind = match want {
            Some(k) => k,
            None => Kind::parse(&sidecar.kind).ok_or_else(|| {
                side_err(format!(
                    "kind {:?}: expected \"policy\" or \"quality\"",
                    sidecar.kind
                ))
            })?,
        };
        let src = format!("sidecar {}", sidecar_path.display());
        sidecar
            .check_contract(kind)
            .map_err(|(t, p, e, f)| mismatch(&src, &t, p, e, f))?;
        let found = sha256_hex(&onnx_bytes);
        if !found.eq_ignore_ascii_case(&sidecar.onnx_sha256) {
            return Err(InferError::HashMismatch {
                onnx: onnx_path.to_path_buf(),
                sidecar: sidecar_path.to_path_buf(),
                expected: sidecar.onnx_sha256.clone(),
                found,
            });
        }
        let image_dtype = sidecar.image_dtype().expect("checked by check_contract");
        let (plan, logit_output) = build_plan(&onnx_bytes, &sidecar, onnx_path, image_dtype, kind)?;
        let terr = |e: TractError| InferError::Model {
            path: onnx_path.to_path_buf(),
            msg: format!("{e:#}"),
        };
        let state = plan.spawn().map_err(terr)?;
        let memory = sidecar
            .state
            .iter()
            .map(|st| {
                let dt = Dtype::parse(&st.dtype).expect("checked by check_contract");
                let shape = batch_one(&st.shape).expect("checked by check_contract");
                Tensor::zero_dt(datum(dt), &shape)
                    .map(Arc::new)
                    .map_err(terr)
            })
            .collect::<Result<Vec<_>>>()?;
        let mut net = Network {
            kind,
            onnx_path: onnx_path.to_path_buf(),
            sidecar,
            image_dtype,
            state,
            image: Arc::new(
                Tensor::zero_dt(datum(image_dtype), &[1, 1, IMAGE_SIZE, IMAGE_SIZE])
                    .map_err(terr)?,
            ),
            orientation: Arc::new(Tensor::zero::<f32>(&[1, 4]).map_err(terr)?),
            wrench: Arc::new(Tensor::zero::<f32>(&[1, 6]).map_err(terr)?),
            position: Arc::new(Tensor::zero::<f64>(&[1, 3]).map_err(terr)?),
            memory,
            output: [0.0; 7],
            logit_output,
        };
        // One step at load: checks what the runtime really produces and does tract's
        // first-run work here rather than in the first control period.
        let width = net.step_raw()?;
        debug_assert_eq!(width, kind.output_width());
        net.reset()?;
        Ok(net)
    }

    /// Which graph this is.
    pub fn kind(&self) -> Kind {
        self.kind
    }

    /// The sidecar this network was checked against.
    pub fn sidecar(&self) -> &Sidecar {
        &self.sidecar
    }

    /// The ONNX file this network was loaded from.
    pub fn onnx_path(&self) -> &Path {
        &self.onnx_path
    }

    /// Whether the graph carries a memory from step to step (a policy with `history_lag` > 0).
    pub fn is_stateful(&self) -> bool {
        !self.memory.is_empty()
    }

    /// Forgets the memory (a new scan starts): every state tensor back to zeros, the state
    /// after reset of the export contract. A stateless graph has nothing to forget.
    pub fn reset(&mut self) -> Result<()> {
        let path = &self.onnx_path;
        for t in &mut self.memory {
            Arc::make_mut(t)
                .try_as_plain_ram_mut()
                .map_err(|e| InferError::Runtime {
                    path: path.clone(),
                    msg: format!("{e:#}"),
                })?
                .as_bytes_mut()
                .fill(0);
        }
        Ok(())
    }

    /// Runs one observation; the raw, finite output (7 action components or 1 probability).
    pub fn run(&mut self, obs: &Observation) -> Result<&[f64]> {
        self.run_parts(&obs.image, &obs.orientation, &obs.wrench, &obs.position)
    }

    /// As [`Network::run`], from borrowed parts (e.g. an image in a shared-memory sample).
    /// `position` (probe in `base`, m) is read only by a graph with memory.
    pub fn run_parts(
        &mut self,
        image: &[u8],
        orientation: &[f64; 4],
        wrench: &[f64; 6],
        position: &[f64; 3],
    ) -> Result<&[f64]> {
        let (o, w) = check_inputs(image, orientation, wrench)?;
        if self.is_stateful() && !position.iter().all(|v| v.is_finite()) {
            return Err(InferError::InvalidInput {
                field: "position",
                msg: format!("{position:?}: expected a finite probe position in base, m"),
            });
        }
        let path = &self.onnx_path;
        let terr = |e: TractError| InferError::Runtime {
            path: path.clone(),
            msg: format!("{e:#}"),
        };
        // Unshared after the previous step (tract dropped its clones), so no copy happens.
        let t = Arc::make_mut(&mut self.image);
        let mut view = t.try_as_plain_ram_mut().map_err(terr)?;
        match self.image_dtype {
            Dtype::F32 => {
                let dst = view.as_slice_mut::<f32>().map_err(terr)?;
                for (d, &s) in dst.iter_mut().zip(image) {
                    *d = f32::from(s);
                }
            }
            Dtype::U8 => view
                .as_slice_mut::<u8>()
                .map_err(terr)?
                .copy_from_slice(image),
            Dtype::F64 => unreachable!("check_contract allows float32 or uint8 images"),
        }
        write_f32(&mut self.orientation, &o).map_err(terr)?;
        write_f32(&mut self.wrench, &w).map_err(terr)?;
        if self.is_stateful() {
            Arc::make_mut(&mut self.position)
                .try_as_plain_ram_mut()
                .map_err(terr)?
                .as_slice_mut::<f64>()
                .map_err(terr)?
                .copy_from_slice(position);
        }
        let n = self.step_raw()?;
        let out = &self.output[..n];
        if out.iter().any(|v| !v.is_finite()) {
            return Err(InferError::NonFinite {
                tensor: self.kind.output_name(),
                values: out.to_vec(),
            });
        }
        Ok(out)
    }

    /// Runs tract on the current input tensors; copies the output into `self.output`.
    ///
    /// Inside a [`recycling`] scope: tract allocates every op's output on each run, and with
    /// the recycling allocator installed those blocks come from this thread's pool after
    /// warm-up, so a step makes no system allocation. The outputs are dropped in the scope
    /// too, so their blocks are pooled for the next step.
    fn step_raw(&mut self) -> Result<usize> {
        recycling(|| self.step_tract())
    }

    fn step_tract(&mut self) -> Result<usize> {
        let path = &self.onnx_path;
        let terr = |e: TractError| InferError::Runtime {
            path: path.clone(),
            msg: format!("{e:#}"),
        };
        let mut inputs = tvec![
            self.image.clone().into_tvalue(),
            self.orientation.clone().into_tvalue(),
            self.wrench.clone().into_tvalue(),
        ];
        if self.is_stateful() {
            inputs.push(self.position.clone().into_tvalue());
            inputs.extend(self.memory.iter().map(|t| t.clone().into_tvalue()));
        }
        let outputs = self.state.run(inputs).map_err(terr)?;
        let width = self.kind.output_width();
        let name = self.kind.output_name();
        if outputs.len() != 1 + self.memory.len() {
            return Err(mismatch(
                "runtime output",
                name,
                "count",
                (1 + self.memory.len()).to_string(),
                outputs.len().to_string(),
            ));
        }
        let out = &outputs[0];
        // The next state replaces this one in place (copied, not kept: the output blocks go
        // back to the pool when `outputs` drops, inside the recycling scope).
        for (i, (next, slot)) in outputs[1..].iter().zip(&mut self.memory).enumerate() {
            if next.shape() != slot.shape() || next.datum_type() != slot.datum_type() {
                let spec = &self.sidecar.state[i];
                return Err(mismatch(
                    "runtime output",
                    &spec.output,
                    "shape",
                    format!("{:?} {:?}", slot.datum_type(), slot.shape()),
                    format!("{:?} {:?}", next.datum_type(), next.shape()),
                ));
            }
            let src = next.try_as_plain_ram().map_err(terr)?;
            Arc::make_mut(slot)
                .try_as_plain_ram_mut()
                .map_err(terr)?
                .as_bytes_mut()
                .copy_from_slice(src.as_bytes());
        }
        if out.shape() != [1, width] || out.datum_type() != DatumType::F32 {
            return Err(mismatch(
                "runtime output",
                name,
                "shape",
                format!("float32 [1, {width}]"),
                format!("{:?} {:?}", out.datum_type(), out.shape()),
            ));
        }
        let view = out.try_as_plain_ram().map_err(terr)?;
        for (d, &s) in self
            .output
            .iter_mut()
            .zip(view.as_slice::<f32>().map_err(terr)?)
        {
            *d = if self.logit_output {
                sigmoid(f64::from(s))
            } else {
                f64::from(s)
            };
        }
        Ok(width)
    }
}

impl Drop for Network {
    /// Gives this thread's pooled blocks back: a pool lives as long as its thread and frees
    /// nothing when the thread ends, so a network done with is the point to return them (any
    /// other network on the thread just warms up again).
    fn drop(&mut self) {
        release_pool();
    }
}

fn write_f32<const N: usize>(t: &mut Arc<Tensor>, v: &[f32; N]) -> TractResult<()> {
    Arc::make_mut(t)
        .try_as_plain_ram_mut()?
        .as_slice_mut::<f32>()?
        .copy_from_slice(v);
    Ok(())
}

/// The input of the graph's final Sigmoid, if the single output is one.
fn sigmoid_input(model: &InferenceModel) -> Option<OutletId> {
    let out = *model.output_outlets().ok()?.first()?;
    let node = model.node(out.node);
    (node.op.name() == "Sigmoid" && node.inputs.len() == 1).then(|| node.inputs[0])
}

/// The logistic function in f64: exact where f32 would round, and NaN in, NaN out.
pub fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// Parses, checks, types (batch 1) and optimises the graph; whether the quality output is a
/// logit that still needs the sigmoid.
fn build_plan(
    bytes: &[u8],
    sidecar: &Sidecar,
    path: &Path,
    image: Dtype,
    kind: Kind,
) -> Result<(Plan, bool)> {
    let terr = |e: TractError| InferError::Model {
        path: path.to_path_buf(),
        msg: format!("{e:#}"),
    };
    let mut model = tract_onnx::onnx()
        .model_for_read(&mut &bytes[..])
        .map_err(terr)?;
    check_graph(&model, sidecar, path)?;
    let logit = if kind == Kind::Quality {
        sigmoid_input(&model)
    } else {
        None
    };
    if let Some(logit) = logit {
        // tract 0.23's Sigmoid is a clamped rational approximation that maps NaN to 4.8e-7
        // (measured on tests/data/infer/nan; onnxruntime gives NaN), which would hide a
        // diverged network behind a plausible "bad state" score. Run up to the logit instead
        // and apply the sigmoid here, where NaN stays NaN.
        model.select_output_outlets(&[logit]).map_err(terr)?;
    }
    let mut model = model
        .with_input_fact(
            0,
            InferenceFact::dt_shape(datum(image), [1, 1, IMAGE_SIZE, IMAGE_SIZE]),
        )
        .and_then(|m| m.with_input_fact(1, InferenceFact::dt_shape(DatumType::F32, [1, 4])))
        .and_then(|m| m.with_input_fact(2, InferenceFact::dt_shape(DatumType::F32, [1, 6])))
        .map_err(terr)?;
    if !sidecar.state.is_empty() {
        model = model
            .with_input_fact(3, InferenceFact::dt_shape(DatumType::F64, [1, 3]))
            .map_err(terr)?;
        for (i, st) in sidecar.state.iter().enumerate() {
            let dt = Dtype::parse(&st.dtype).expect("checked by check_contract");
            let shape = batch_one(&st.shape).expect("checked by check_contract");
            model = model
                .with_input_fact(4 + i, InferenceFact::dt_shape(datum(dt), shape))
                .map_err(terr)?;
        }
    }
    let typed = model.into_optimized().map_err(terr)?;
    let fact = typed.output_fact(0).map_err(terr)?;
    let width = kind.output_width();
    if fact.shape.as_concrete() != Some(&[1, width][..]) || fact.datum_type != DatumType::F32 {
        return Err(mismatch(
            &format!("ONNX graph {} (typed for batch 1)", path.display()),
            kind.output_name(),
            "shape",
            format!("float32 [1, {width}]"),
            format!("{:?} {:?}", fact.datum_type, fact.shape),
        ));
    }
    Ok((typed.into_runnable().map_err(terr)?, logit.is_some()))
}

/// Checks an observation against the boundary conventions; its orientation and wrench as f32.
pub fn check_inputs(
    image: &[u8],
    orientation: &[f64; 4],
    wrench: &[f64; 6],
) -> Result<([f32; 4], [f32; 6])> {
    if image.len() != PIXELS {
        return Err(InferError::InvalidInput {
            field: "image",
            msg: format!(
                "{} bytes: expected {IMAGE_SIZE}x{IMAGE_SIZE} = {PIXELS} (row-major, row 0 at the transducer face)",
                image.len()
            ),
        });
    }
    let fits = |v: f64| v.is_finite() && v.abs() <= f64::from(f32::MAX);
    if !orientation.iter().all(|&v| fits(v)) {
        return Err(InferError::InvalidInput {
            field: "orientation",
            msg: format!("{orientation:?}: expected finite [w, x, y, z]"),
        });
    }
    let norm = orientation.iter().map(|v| v * v).sum::<f64>().sqrt();
    if (norm - 1.0).abs() > UNIT_NORM_TOLERANCE || orientation[0] < 0.0 {
        return Err(InferError::InvalidInput {
            field: "orientation",
            msg: format!(
                "{orientation:?} (norm {norm:.6}): expected a unit quaternion [w, x, y, z] with w >= 0 \
                 (us_core::quat::to_wxyz)"
            ),
        });
    }
    if !wrench.iter().all(|&v| fits(v)) {
        return Err(InferError::InvalidInput {
            field: "wrench",
            msg: format!("{wrench:?}: expected finite [fx, fy, fz, tx, ty, tz] in N and N m within f32 range"),
        });
    }
    Ok((orientation.map(|v| v as f32), wrench.map(|v| v as f32)))
}

/// The policy pi(s) -> a.
#[derive(Debug)]
pub struct PolicyNetwork(Network);

impl PolicyNetwork {
    /// Loads a policy graph; a sidecar of another kind is an error.
    pub fn load(onnx_path: impl AsRef<Path>, sidecar_path: impl AsRef<Path>) -> Result<Self> {
        Network::load_kind(onnx_path, sidecar_path, Kind::Policy).map(PolicyNetwork)
    }

    /// Loads `dir/policy.onnx` with `dir/policy.json` (the layout `us-train export` writes).
    pub fn from_dir(dir: impl AsRef<Path>) -> Result<Self> {
        let d = dir.as_ref();
        Self::load(d.join("policy.onnx"), d.join("policy.json"))
    }

    /// The action for one observation; `NonFinite` if the network produced NaN or infinity.
    /// A policy with memory also reads the observation's position and steps its memory.
    pub fn act(&mut self, obs: &Observation) -> Result<Action> {
        self.act_parts(&obs.image, &obs.orientation, &obs.wrench, &obs.position)
    }

    /// As [`PolicyNetwork::act`], from borrowed parts.
    pub fn act_parts(
        &mut self,
        image: &[u8],
        orientation: &[f64; 4],
        wrench: &[f64; 6],
        position: &[f64; 3],
    ) -> Result<Action> {
        let out = self.0.run_parts(image, orientation, wrench, position)?;
        Ok(Action::from_array(std::array::from_fn(|i| out[i])))
    }

    /// Forgets the memory of a policy with memory (call at the start of every scan).
    pub fn reset(&mut self) -> Result<()> {
        self.0.reset()
    }

    /// Whether this policy carries a memory across steps.
    pub fn is_stateful(&self) -> bool {
        self.0.is_stateful()
    }

    /// The underlying network.
    pub fn network(&self) -> &Network {
        &self.0
    }
}

/// The state-quality network q(s) in [0, 1].
#[derive(Debug)]
pub struct QualityNetwork(Network);

impl QualityNetwork {
    /// Loads a quality graph; a sidecar of another kind is an error.
    pub fn load(onnx_path: impl AsRef<Path>, sidecar_path: impl AsRef<Path>) -> Result<Self> {
        Network::load_kind(onnx_path, sidecar_path, Kind::Quality).map(QualityNetwork)
    }

    /// Loads `dir/quality.onnx` with `dir/quality.json`.
    pub fn from_dir(dir: impl AsRef<Path>) -> Result<Self> {
        let d = dir.as_ref();
        Self::load(d.join("quality.onnx"), d.join("quality.json"))
    }

    /// q(s) for one observation; `NonFinite` for NaN/inf, `OutOfRange` outside [0, 1].
    pub fn score(&mut self, obs: &Observation) -> Result<f64> {
        self.score_parts(&obs.image, &obs.orientation, &obs.wrench)
    }

    /// As [`QualityNetwork::score`], from borrowed parts.
    pub fn score_parts(
        &mut self,
        image: &[u8],
        orientation: &[f64; 4],
        wrench: &[f64; 6],
    ) -> Result<f64> {
        // The quality graph is stateless: it takes no position.
        let q = self.0.run_parts(image, orientation, wrench, &[0.0; 3])?[0];
        if !(0.0..=1.0).contains(&q) {
            return Err(InferError::OutOfRange { value: q });
        }
        Ok(q)
    }

    /// The underlying network.
    pub fn network(&self) -> &Network {
        &self.0
    }
}
