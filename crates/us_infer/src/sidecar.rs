//! The JSON sidecar `us-train export` writes beside each ONNX file, and the export contract
//! (python/train/us_train/train/export.py) it is checked against. Pure logic, no I/O.

use serde::Deserialize;
use us_core::IMAGE_SIZE;

/// Which of the two exported graphs a file holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// pi(s) -> a: output `action` (N, 7).
    Policy,
    /// q(s) in [0, 1]: output `quality` (N, 1).
    Quality,
}

impl Kind {
    /// The sidecar's `kind` string.
    pub fn as_str(self) -> &'static str {
        match self {
            Kind::Policy => "policy",
            Kind::Quality => "quality",
        }
    }

    /// Parses the sidecar's `kind` string.
    pub fn parse(s: &str) -> Option<Kind> {
        match s {
            "policy" => Some(Kind::Policy),
            "quality" => Some(Kind::Quality),
            _ => None,
        }
    }

    /// Name of the graph's single output tensor.
    pub fn output_name(self) -> &'static str {
        match self {
            Kind::Policy => "action",
            Kind::Quality => "quality",
        }
    }

    /// Width of the output: 7 action components or 1 probability.
    pub fn output_width(self) -> usize {
        match self {
            Kind::Policy => 7,
            Kind::Quality => 1,
        }
    }
}

/// One dimension of a tensor shape: a fixed size or a named symbolic (batch) dimension.
#[derive(Clone, Debug, PartialEq, Eq, Deserialize)]
#[serde(untagged)]
pub enum Dim {
    /// A concrete size.
    Fixed(u64),
    /// A symbolic size such as the batch `N`.
    Symbol(String),
}

impl std::fmt::Display for Dim {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Dim::Fixed(n) => write!(f, "{n}"),
            Dim::Symbol(s) => write!(f, "{s}"),
        }
    }
}

/// Formats a shape as `[N, 1, 224, 224]`.
pub fn shape_string(shape: &[Dim]) -> String {
    let parts: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    format!("[{}]", parts.join(", "))
}

/// Element type of an input or output.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dtype {
    /// 32-bit float.
    F32,
    /// 8-bit unsigned integer (image pixels).
    U8,
    /// 64-bit float (probe positions, where a millimetre step must survive a half-metre value).
    F64,
}

impl Dtype {
    /// Parses the sidecar's dtype string (numpy spelling).
    pub fn parse(s: &str) -> Option<Dtype> {
        match s {
            "float32" => Some(Dtype::F32),
            "uint8" => Some(Dtype::U8),
            "float64" => Some(Dtype::F64),
            _ => None,
        }
    }

    /// The numpy spelling used in the sidecar.
    pub fn as_str(self) -> &'static str {
        match self {
            Dtype::F32 => "float32",
            Dtype::U8 => "uint8",
            Dtype::F64 => "float64",
        }
    }
}

/// Name, shape and dtype of one graph input or output, as the sidecar lists it.
#[derive(Clone, Debug, PartialEq, Deserialize)]
pub struct TensorSpec {
    /// Tensor name in the ONNX graph.
    pub name: String,
    /// Shape; the first dimension is the symbolic batch `N`.
    pub shape: Vec<Dim>,
    /// Element type, numpy spelling (`float32`, `uint8`).
    pub dtype: String,
}

/// One tensor a stateful policy carries across steps: fed as `input`, returned as `output`,
/// and fed back at the next step (zeros after reset).
#[derive(Clone, Debug, PartialEq, Deserialize)]
pub struct StateSpec {
    /// Name of the graph input that takes the state.
    pub input: String,
    /// Name of the graph output that gives the next state.
    pub output: String,
    /// Shape; the first dimension is the symbolic batch `N`.
    pub shape: Vec<Dim>,
    /// Element type, numpy spelling.
    pub dtype: String,
}

/// The parsed sidecar (`policy.json` / `quality.json`); unknown extra keys are allowed.
#[derive(Clone, Debug, Deserialize)]
pub struct Sidecar {
    /// Always `onnx`.
    pub format: String,
    /// `policy` or `quality`.
    pub kind: String,
    /// File name of the ONNX graph this sidecar describes.
    pub file: String,
    /// ONNX opset the graph was exported with.
    pub opset: u32,
    /// `image`, `orientation`, `wrench` (then `position` and the state inputs of a policy
    /// with memory), in the graph's input order.
    pub inputs: Vec<TensorSpec>,
    /// `action` or `quality` (then the state outputs of a policy with memory).
    pub outputs: Vec<TensorSpec>,
    /// What a policy with memory carries across steps (empty: a stateless graph).
    #[serde(default)]
    pub state: Vec<StateSpec>,
    /// Normalisation statistics (already folded into the graph; kept for the record).
    pub normalization: serde_json::Value,
    /// Architecture of the exported network.
    pub model_config: serde_json::Value,
    /// SHA-256 of the torch state dict the graph was exported from.
    pub weights_sha256: String,
    /// SHA-256 of the ONNX file's bytes.
    pub onnx_sha256: String,
    /// Largest |torch - onnxruntime| measured at export.
    #[serde(default)]
    pub onnxruntime_max_abs_diff: Option<f64>,
}

/// Names of the graph inputs, in order (ARCHITECTURE.md, "Arrays at every boundary").
pub const INPUT_NAMES: [&str; 3] = ["image", "orientation", "wrench"];
/// The input a policy with memory takes after [`INPUT_NAMES`]: the probe position in `base`.
pub const POSITION_INPUT: &str = "position";

/// The shape every exported graph must declare for input `i` (batch symbolic).
pub fn contract_input_shape(i: usize) -> Vec<Dim> {
    let n = Dim::Symbol("N".into());
    match i {
        0 => vec![
            n,
            Dim::Fixed(1),
            Dim::Fixed(IMAGE_SIZE as u64),
            Dim::Fixed(IMAGE_SIZE as u64),
        ],
        1 => vec![n, Dim::Fixed(4)],
        _ => vec![n, Dim::Fixed(6)],
    }
}

fn same_shape(want: &[Dim], got: &[Dim]) -> bool {
    // Any symbol name matches any other: only fixed sizes are part of the contract.
    want.len() == got.len()
        && want.iter().zip(got).all(|(w, g)| match (w, g) {
            (Dim::Fixed(a), Dim::Fixed(b)) => a == b,
            (Dim::Symbol(_), Dim::Symbol(_)) => true,
            _ => false,
        })
}

/// A contract violation found in a sidecar: (tensor, property, expected, found).
pub type Violation = (String, &'static str, String, String);

impl Sidecar {
    /// Parses sidecar JSON text; the error names the missing or malformed field.
    pub fn parse(text: &str) -> Result<Sidecar, String> {
        serde_json::from_str(text)
            .map_err(|e| format!("{e} (expected the JSON `us-train export` writes)"))
    }

    /// The image input's element type (the exporter allows float32 or uint8).
    pub fn image_dtype(&self) -> Option<Dtype> {
        self.inputs.first().and_then(|s| Dtype::parse(&s.dtype))
    }

    /// Inputs of the graph: the three of the contract, plus `position` and one per state tensor.
    pub fn input_count(&self) -> usize {
        if self.state.is_empty() {
            INPUT_NAMES.len()
        } else {
            INPUT_NAMES.len() + 1 + self.state.len()
        }
    }

    /// Checks the sidecar against the export contract for `kind`; the first violation found.
    pub fn check_contract(&self, kind: Kind) -> Result<(), Violation> {
        let v = |t: &str, p, e: String, f: String| Err((t.to_string(), p, e, f));
        if self.format != "onnx" {
            return v(
                "<file>",
                "format",
                "\"onnx\"".into(),
                format!("{:?}", self.format),
            );
        }
        if self.kind != kind.as_str() {
            return v(
                "<file>",
                "kind",
                format!("{:?}", kind.as_str()),
                format!("{:?}", self.kind),
            );
        }
        if self.onnx_sha256.len() != 64 || !self.onnx_sha256.bytes().all(|b| b.is_ascii_hexdigit())
        {
            return v(
                "<file>",
                "onnx_sha256",
                "64 hex digits".into(),
                format!("{:?}", self.onnx_sha256),
            );
        }
        if !self.state.is_empty() && kind != Kind::Policy {
            return v(
                "state",
                "count",
                "0 (only a policy carries state)".into(),
                self.state.len().to_string(),
            );
        }
        let want_inputs = self.input_count();
        if self.inputs.len() != want_inputs {
            return v(
                "inputs",
                "count",
                format!(
                    "{want_inputs}: {INPUT_NAMES:?}{}",
                    if self.state.is_empty() {
                        String::new()
                    } else {
                        format!(", {POSITION_INPUT:?} and {} state inputs", self.state.len())
                    }
                ),
                self.inputs.len().to_string(),
            );
        }
        for (i, spec) in self.inputs.iter().enumerate().take(INPUT_NAMES.len()) {
            let name = INPUT_NAMES[i];
            if spec.name != name {
                return v(
                    name,
                    "name",
                    format!("{name:?} at input {i}"),
                    format!("{:?}", spec.name),
                );
            }
            let want = contract_input_shape(i);
            if !same_shape(&want, &spec.shape) {
                return v(
                    name,
                    "shape",
                    shape_string(&want),
                    shape_string(&spec.shape),
                );
            }
            let ok = match i {
                0 => matches!(Dtype::parse(&spec.dtype), Some(Dtype::F32 | Dtype::U8)),
                _ => spec.dtype == "float32",
            };
            if !ok {
                let e = if i == 0 {
                    "float32 or uint8"
                } else {
                    "float32"
                };
                return v(name, "dtype", e.into(), format!("{:?}", spec.dtype));
            }
        }
        if !self.state.is_empty() {
            let pos = &self.inputs[INPUT_NAMES.len()];
            let want = [Dim::Symbol("N".into()), Dim::Fixed(3)];
            if pos.name != POSITION_INPUT
                || !same_shape(&want, &pos.shape)
                || pos.dtype != "float64"
            {
                return v(
                    POSITION_INPUT,
                    "name, shape and dtype",
                    format!(
                        "{POSITION_INPUT:?} float64 [N, 3] at input {}",
                        INPUT_NAMES.len()
                    ),
                    format!("{:?} {} {}", pos.name, pos.dtype, shape_string(&pos.shape)),
                );
            }
            let first = INPUT_NAMES.len() + 1;
            for (i, st) in self.state.iter().enumerate() {
                if Dtype::parse(&st.dtype).is_none()
                    || !matches!(st.shape.first(), Some(Dim::Symbol(_)))
                    || st.shape[1..].iter().any(|d| !matches!(d, Dim::Fixed(_)))
                {
                    return v(
                        &st.input,
                        "state shape and dtype",
                        "[N, fixed sizes...] of float32, float64 or uint8".into(),
                        format!("{} {}", st.dtype, shape_string(&st.shape)),
                    );
                }
                let Some(output) = self.outputs.get(1 + i) else {
                    return v(
                        "outputs",
                        "count",
                        format!(
                            "{} (the action and {} state outputs)",
                            1 + self.state.len(),
                            self.state.len()
                        ),
                        self.outputs.len().to_string(),
                    );
                };
                for (spec, name, at) in [
                    (&self.inputs[first + i], &st.input, "input"),
                    (output, &st.output, "output"),
                ] {
                    if spec.name != *name
                        || spec.dtype != st.dtype
                        || !same_shape(&st.shape, &spec.shape)
                    {
                        return v(
                            name,
                            "state",
                            format!(
                                "{at} {name:?} {} {} (sidecar state)",
                                st.dtype,
                                shape_string(&st.shape)
                            ),
                            format!(
                                "{:?} {} {}",
                                spec.name,
                                spec.dtype,
                                shape_string(&spec.shape)
                            ),
                        );
                    }
                }
            }
        }
        let out = kind.output_name();
        let Some(spec) = self
            .outputs
            .first()
            .filter(|_| self.outputs.len() == 1 + self.state.len())
        else {
            return v(
                "outputs",
                "count",
                format!(
                    "{} ({out:?} and {} state outputs)",
                    1 + self.state.len(),
                    self.state.len()
                ),
                self.outputs.len().to_string(),
            );
        };
        if spec.name != out {
            return v(out, "name", format!("{out:?}"), format!("{:?}", spec.name));
        }
        let want = [
            Dim::Symbol("N".into()),
            Dim::Fixed(kind.output_width() as u64),
        ];
        if !same_shape(&want, &spec.shape) {
            return v(out, "shape", shape_string(&want), shape_string(&spec.shape));
        }
        if spec.dtype != "float32" {
            return v(out, "dtype", "float32".into(), format!("{:?}", spec.dtype));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn good(kind: &str, out: &str, width: u64) -> String {
        format!(
            r#"{{"format":"onnx","kind":"{kind}","file":"{kind}.onnx","opset":17,
            "inputs":[{{"name":"image","shape":["N",1,224,224],"dtype":"float32"}},
                      {{"name":"orientation","shape":["N",4],"dtype":"float32"}},
                      {{"name":"wrench","shape":["N",6],"dtype":"float32"}}],
            "outputs":[{{"name":"{out}","shape":["N",{width}],"dtype":"float32"}}],
            "normalization":{{}},"model_config":{{}},"weights_sha256":"00",
            "onnx_sha256":"{}"}}"#,
            "ab".repeat(32)
        )
    }

    #[test]
    fn contract_sidecars_pass() {
        let p = Sidecar::parse(&good("policy", "action", 7)).unwrap();
        p.check_contract(Kind::Policy).unwrap();
        let q = Sidecar::parse(&good("quality", "quality", 1)).unwrap();
        q.check_contract(Kind::Quality).unwrap();
        assert_eq!(p.image_dtype(), Some(Dtype::F32));
    }

    #[test]
    fn wrong_kind_is_named() {
        let p = Sidecar::parse(&good("policy", "action", 7)).unwrap();
        let (t, prop, e, f) = p.check_contract(Kind::Quality).unwrap_err();
        assert_eq!((t.as_str(), prop), ("<file>", "kind"));
        assert_eq!((e.as_str(), f.as_str()), ("\"quality\"", "\"policy\""));
    }

    #[test]
    fn wrong_wrench_width_is_named() {
        let text = good("policy", "action", 7).replace(r#"["N",6]"#, r#"["N",3]"#);
        let (t, prop, e, f) = Sidecar::parse(&text)
            .unwrap()
            .check_contract(Kind::Policy)
            .unwrap_err();
        assert_eq!((t.as_str(), prop), ("wrench", "shape"));
        assert_eq!((e.as_str(), f.as_str()), ("[N, 6]", "[N, 3]"));
    }

    #[test]
    fn wrong_output_width_is_named() {
        let text = good("policy", "action", 6);
        let (t, prop, ..) = Sidecar::parse(&text)
            .unwrap()
            .check_contract(Kind::Policy)
            .unwrap_err();
        assert_eq!((t.as_str(), prop), ("action", "shape"));
    }

    #[test]
    fn missing_field_is_named() {
        let text = good("policy", "action", 7).replace(r#""onnx_sha256""#, r#""other""#);
        let e = Sidecar::parse(&text).unwrap_err();
        assert!(e.contains("missing field `onnx_sha256`"), "{e}");
    }

    #[test]
    fn fixed_batch_does_not_match_symbolic_batch() {
        let text = good("policy", "action", 7).replace(r#"["N",4]"#, r#"[1,4]"#);
        let (t, prop, ..) = Sidecar::parse(&text)
            .unwrap()
            .check_contract(Kind::Policy)
            .unwrap_err();
        assert_eq!((t.as_str(), prop), ("orientation", "shape"));
    }
}
