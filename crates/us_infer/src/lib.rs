//! `us_infer`: runs the trained policy and state-quality networks exported
//! from Python (ONNX through tract) with their normalisation sidecar.
