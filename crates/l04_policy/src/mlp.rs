//! An exported MLP, read from ONNX into fixed matrices at load and run without allocating.
//!
//! Accepted graphs are chains (each node takes the previous node's output plus constants), as
//! `torch.onnx.export` writes an `nn.Sequential` actor: `Gemm` (any `transB`, `alpha`, `beta`),
//! or `MatMul` + `Add`; the activations `Relu`, `Elu`, `Tanh`, `LeakyRelu`, `Sigmoid`; `Clip`;
//! element-wise `Add`/`Sub`/`Mul`/`Div` by constants (observation normalisation baked into the
//! model); `Identity`/`Flatten`/`Constant`. Anything else is refused naming the operator.
//! Constant element-wise steps are folded into the neighbouring dense layer at load.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use prost::Message;
use thiserror::Error;

use crate::onnx::{self, AttributeProto, ModelProto, NodeProto, TensorProto};

#[derive(Debug, Error)]
pub enum PolicyError {
    #[error("{path}: cannot read: {source}")]
    Read { path: String, source: std::io::Error },
    #[error("not an ONNX model: {0}")]
    Decode(#[from] prost::DecodeError),
    #[error("the model has no graph")]
    NoGraph,
    #[error("the graph has {inputs} inputs and {outputs} outputs; a policy has one of each")]
    Arity { inputs: usize, outputs: usize },
    #[error("input/output `{name}` has shape {shape:?}; a policy takes [1, n], [batch, n] or [n] floats")]
    Shape { name: String, shape: Vec<String> },
    #[error(
        "node `{node}`: operator `{op}` is not supported (supported: Gemm, MatMul, Add, Sub, Mul, Div, Relu, Elu, Tanh, LeakyRelu, Sigmoid, Clip, Identity, Flatten, Constant)"
    )]
    Unsupported { node: String, op: String },
    #[error("node `{node}` ({op}): {problem}")]
    Node { node: String, op: String, problem: String },
    #[error("the graph is not a chain from `{input}` to `{output}`: {problem}")]
    NotAChain { input: String, output: String, problem: String },
    #[error("tensor `{name}`: {problem}")]
    Tensor { name: String, problem: String },
    #[error("the model computes {found} outputs, its declared output has {declared}")]
    OutputSize { found: usize, declared: usize },
    #[error("observation has {found} values, the model takes {expected}")]
    InputLength { found: usize, expected: usize },
    #[error("action buffer has {found} values, the model gives {expected}")]
    OutputLength { found: usize, expected: usize },
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Activation {
    Relu,
    Elu(f32),
    Tanh,
    LeakyRelu(f32),
    Sigmoid,
    Clip(f32, f32),
}

impl Activation {
    /// Applies the activation to a whole layer. One loop per kind, branch-free bodies, so the
    /// compiler vectorises them; Elu and Sigmoid use [`fast_exp`] (libm's exp is a call per element).
    fn apply_all(self, xs: &mut [f32]) {
        match self {
            Activation::Relu => xs.iter_mut().for_each(|x| *x = x.max(0.0)),
            Activation::Elu(a) => xs.iter_mut().for_each(|x| {
                let neg = a * (fast_exp(x.min(0.0)) - 1.0);
                *x = if *x > 0.0 { *x } else { neg };
            }),
            Activation::Tanh => xs.iter_mut().for_each(|x| *x = x.tanh()),
            Activation::LeakyRelu(a) => xs.iter_mut().for_each(|x| *x = if *x >= 0.0 { *x } else { a * *x }),
            Activation::Sigmoid => xs.iter_mut().for_each(|x| *x = 1.0 / (1.0 + fast_exp(-*x))),
            Activation::Clip(lo, hi) => xs.iter_mut().for_each(|x| *x = x.clamp(lo, hi)),
        }
    }
}

/// e^x for f32, branch-free: x = n·ln2 + r with |r| ≤ ln2/2, e^r by a degree-6 polynomial
/// (relative error < 2e-7 on [-87, 88]), 2^n through the exponent bits. Inputs are clamped
/// to that range (e^-87 ≈ 0 and e^88 ≈ f32::MAX, far outside what a trained MLP produces).
#[inline(always)]
pub fn fast_exp(x: f32) -> f32 {
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    let x = x.clamp(-87.0, 88.0);
    let n = (x * std::f32::consts::LOG2_E).round();
    let r = x - n * LN2_HI - n * LN2_LO;
    let p = 1.0 + r * (1.0 + r * (0.5 + r * (1.0 / 6.0 + r * (1.0 / 24.0 + r * (1.0 / 120.0 + r * (1.0 / 720.0))))));
    f32::from_bits(((n as i32 + 127) as u32) << 23) * p
}

#[derive(Clone, Debug)]
enum Step {
    /// y = W x + b, W row-major (outputs × inputs).
    Dense {
        w: Vec<f32>,
        b: Vec<f32>,
        inputs: usize,
        outputs: usize,
    },
    /// y = x · scale + shift, element-wise (broadcast constants).
    Affine {
        scale: Vec<f32>,
        shift: Vec<f32>,
    },
    Act(Activation),
}

/// A loaded policy: run it with [`Mlp::run`].
#[derive(Clone, Debug)]
pub struct Mlp {
    pub input_name: String,
    pub output_name: String,
    pub input_size: usize,
    pub output_size: usize,
    /// `metadata_props` of the file (the contract, when the exporter wrote one).
    pub metadata: BTreeMap<String, String>,
    pub producer: String,
    /// Layer widths, input first (for `l04 policy inspect`).
    pub widths: Vec<usize>,
    pub activations: Vec<Activation>,
    steps: Vec<Step>,
    buffers: [Vec<f32>; 2],
    input_f32: Vec<f32>,
    fma: bool,
}

fn attr<'a>(node: &'a NodeProto, name: &str) -> Option<&'a AttributeProto> {
    node.attribute.iter().find(|a| a.name == name)
}

pub(crate) fn tensor_values(t: &TensorProto) -> Result<Vec<f32>, PolicyError> {
    let bad = |problem: &str| PolicyError::Tensor { name: t.name.clone(), problem: problem.to_owned() };
    if t.data_location == 1 || !t.external_data.is_empty() {
        return Err(bad("external data is not supported (export with the weights inside the file)"));
    }
    let count: i64 = t.dims.iter().product();
    let values: Vec<f32> = match t.data_type {
        onnx::DATA_TYPE_FLOAT if !t.raw_data.is_empty() => t.raw_data.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect(),
        onnx::DATA_TYPE_FLOAT => t.float_data.clone(),
        onnx::DATA_TYPE_DOUBLE if !t.raw_data.is_empty() => {
            t.raw_data.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")) as f32).collect()
        }
        onnx::DATA_TYPE_DOUBLE => t.double_data.iter().map(|&v| v as f32).collect(),
        onnx::DATA_TYPE_INT64 if !t.raw_data.is_empty() => {
            t.raw_data.chunks_exact(8).map(|c| i64::from_le_bytes(c.try_into().expect("8 bytes")) as f32).collect()
        }
        onnx::DATA_TYPE_INT64 => t.int64_data.iter().map(|&v| v as f32).collect(),
        other => return Err(bad(&format!("data type {other} is not float, double or int64"))),
    };
    if values.len() as i64 != count.max(if t.dims.is_empty() { 1 } else { 0 }) {
        return Err(bad(&format!("{} values for dims {:?}", values.len(), t.dims)));
    }
    if values.iter().any(|v| !v.is_finite()) {
        return Err(bad("non-finite weights"));
    }
    Ok(values)
}

fn io_size(v: &onnx::ValueInfoProto) -> Result<usize, PolicyError> {
    let dims: Vec<Option<i64>> = v
        .r#type
        .as_ref()
        .and_then(|t| t.tensor_type.as_ref())
        .and_then(|t| t.shape.as_ref())
        .map(|s| s.dim.iter().map(|d| d.dim_value).collect())
        .unwrap_or_default();
    let shape = || dims.iter().map(|d| d.map_or("?".to_owned(), |v| v.to_string())).collect();
    match dims.as_slice() {
        [Some(n)] if *n > 0 => Ok(*n as usize),
        [first, Some(n)] if *n > 0 && first.is_none_or(|b| b == 1) => Ok(*n as usize),
        _ => Err(PolicyError::Shape { name: v.name.clone(), shape: shape() }),
    }
}

impl Mlp {
    pub fn load(path: &Path) -> Result<Self, PolicyError> {
        let bytes = std::fs::read(path).map_err(|source| PolicyError::Read { path: path.display().to_string(), source })?;
        Self::from_bytes(&bytes)
    }

    pub fn from_bytes(bytes: &[u8]) -> Result<Self, PolicyError> {
        let model = ModelProto::decode(bytes)?;
        let graph = model.graph.as_ref().ok_or(PolicyError::NoGraph)?;
        let mut constants: HashMap<String, (Vec<i64>, Vec<f32>)> = HashMap::new();
        for t in &graph.initializer {
            constants.insert(t.name.clone(), (t.dims.clone(), tensor_values(t)?));
        }
        // Graph inputs that are initializers (older exporters list them) are not inputs.
        let inputs: Vec<_> = graph.input.iter().filter(|i| !constants.contains_key(&i.name)).collect();
        if inputs.len() != 1 || graph.output.len() != 1 {
            return Err(PolicyError::Arity { inputs: inputs.len(), outputs: graph.output.len() });
        }
        let (input, output) = (inputs[0], &graph.output[0]);
        let (input_size, output_size) = (io_size(input)?, io_size(output)?);
        let chain_err = |problem: String| PolicyError::NotAChain { input: input.name.clone(), output: output.name.clone(), problem };

        let mut current = input.name.clone();
        let mut width = input_size;
        let mut steps = Vec::new();
        for node in &graph.node {
            let err = |problem: String| PolicyError::Node { node: node.name.clone(), op: node.op_type.clone(), problem };
            if node.op_type == "Constant" {
                let t = attr(node, "value").and_then(|a| a.t.as_ref()).ok_or_else(|| err("no tensor `value`".into()))?;
                let name = node.output.first().cloned().ok_or_else(|| err("no output".into()))?;
                constants.insert(name, (t.dims.clone(), tensor_values(t)?));
                continue;
            }
            if !node.domain.is_empty() && node.domain != "ai.onnx" {
                return Err(PolicyError::Unsupported { node: node.name.clone(), op: format!("{}::{}", node.domain, node.op_type) });
            }
            let data: Vec<&String> = node.input.iter().filter(|i| !i.is_empty() && !constants.contains_key(*i)).collect();
            if data.len() != 1 || *data[0] != current || node.output.len() != 1 {
                return Err(chain_err(format!("node `{}` ({}) does not take the single running tensor `{current}`", node.name, node.op_type)));
            }
            let constant = |k: usize| node.input.get(k).and_then(|n| constants.get(n));
            let step = match node.op_type.as_str() {
                "Gemm" => {
                    if attr(node, "transA").is_some_and(|a| a.i != 0) {
                        return Err(err("transA = 1 is not supported".into()));
                    }
                    let trans_b = attr(node, "transB").is_some_and(|a| a.i != 0);
                    let alpha = attr(node, "alpha").map_or(1.0, |a| a.f);
                    let beta = attr(node, "beta").map_or(1.0, |a| a.f);
                    let (dims, w) = constant(1).ok_or_else(|| err("B must be a constant".into()))?;
                    let b = constant(2).map(|(_, v)| v.clone());
                    dense(dims, w, b.as_deref(), trans_b, alpha, beta, width).map_err(err)?
                }
                "MatMul" => {
                    let (dims, w) = constant(1).ok_or_else(|| err("the weight must be a constant".into()))?;
                    dense(dims, w, None, false, 1.0, 1.0, width).map_err(err)?
                }
                "Add" | "Sub" | "Mul" | "Div" => {
                    let k = node.input.iter().position(|i| constants.contains_key(i)).ok_or_else(|| err("needs a constant operand".into()))?;
                    let (_, c) = constant(k).expect("found above");
                    let c = broadcast(c, width).map_err(err)?;
                    let first = k == 1; // running tensor is the first operand
                    match (node.op_type.as_str(), first) {
                        ("Add", _) => Step::Affine { scale: vec![1.0; width], shift: c },
                        ("Sub", true) => Step::Affine { scale: vec![1.0; width], shift: c.iter().map(|v| -v).collect() },
                        ("Sub", false) => Step::Affine { scale: vec![-1.0; width], shift: c },
                        ("Mul", _) => Step::Affine { scale: c, shift: vec![0.0; width] },
                        ("Div", true) => {
                            if c.contains(&0.0) {
                                return Err(err("division by a zero constant".into()));
                            }
                            Step::Affine { scale: c.iter().map(|v| 1.0 / v).collect(), shift: vec![0.0; width] }
                        }
                        _ => return Err(err("constant / tensor is not an MLP step".into())),
                    }
                }
                "Relu" => Step::Act(Activation::Relu),
                "Elu" => Step::Act(Activation::Elu(attr(node, "alpha").map_or(1.0, |a| a.f))),
                "Tanh" => Step::Act(Activation::Tanh),
                "LeakyRelu" => Step::Act(Activation::LeakyRelu(attr(node, "alpha").map_or(0.01, |a| a.f))),
                "Sigmoid" => Step::Act(Activation::Sigmoid),
                "Clip" => {
                    let bound = |k: usize, a: &str, default: f32| constant(k).map(|(_, v)| v[0]).or_else(|| attr(node, a).map(|a| a.f)).unwrap_or(default);
                    Step::Act(Activation::Clip(bound(1, "min", f32::NEG_INFINITY), bound(2, "max", f32::INFINITY)))
                }
                "Identity" | "Flatten" => {
                    current = node.output[0].clone();
                    continue;
                }
                other => return Err(PolicyError::Unsupported { node: node.name.clone(), op: other.to_owned() }),
            };
            if let Step::Dense { outputs, .. } = &step {
                width = *outputs;
            }
            steps.push(step);
            current = node.output[0].clone();
        }
        if current != output.name {
            return Err(chain_err(format!("the chain ends in `{current}`")));
        }
        if width != output_size {
            return Err(PolicyError::OutputSize { found: width, declared: output_size });
        }
        let steps = fold(steps);
        let widths = std::iter::once(input_size)
            .chain(steps.iter().filter_map(|s| match s {
                Step::Dense { outputs, .. } => Some(*outputs),
                _ => None,
            }))
            .collect();
        let activations = steps.iter().filter_map(|s| if let Step::Act(a) = s { Some(*a) } else { None }).collect();
        let max_width = steps.iter().fold(input_size, |m, s| match s {
            Step::Dense { outputs, .. } => m.max(*outputs),
            _ => m,
        });
        Ok(Self {
            input_name: input.name.clone(),
            output_name: output.name.clone(),
            input_size,
            output_size,
            metadata: model.metadata_props.iter().map(|p| (p.key.clone(), p.value.clone())).collect(),
            producer: format!("{} {}", model.producer_name, model.producer_version).trim().to_owned(),
            widths,
            activations,
            steps,
            buffers: [vec![0.0; max_width], vec![0.0; max_width]],
            input_f32: vec![0.0; input_size],
            fma: kernel::fma_available(),
        })
    }

    /// One inference: `input` → `output`, no allocation.
    pub fn run(&mut self, input: &[f32], output: &mut [f32]) -> Result<(), PolicyError> {
        if input.len() != self.input_size {
            return Err(PolicyError::InputLength { found: input.len(), expected: self.input_size });
        }
        if output.len() != self.output_size {
            return Err(PolicyError::OutputLength { found: output.len(), expected: self.output_size });
        }
        let [a, b] = &mut self.buffers;
        a[..input.len()].copy_from_slice(input);
        let (mut cur, mut next) = (a, b);
        let mut width = input.len();
        for step in &self.steps {
            match step {
                Step::Dense { w, b, inputs, outputs } => {
                    kernel::dense(w, b, &cur[..*inputs], &mut next[..*outputs], self.fma);
                    std::mem::swap(&mut cur, &mut next);
                    width = *outputs;
                }
                Step::Affine { scale, shift } => {
                    for ((x, s), t) in cur[..width].iter_mut().zip(scale).zip(shift) {
                        *x = *x * s + t;
                    }
                }
                Step::Act(act) => act.apply_all(&mut cur[..width]),
            }
        }
        output.copy_from_slice(&cur[..width]);
        Ok(())
    }

    /// [`Mlp::run`] for f64 observations and actions (converted through buffers held inside).
    pub fn run_f64(&mut self, input: &[f64], output: &mut [f64]) -> Result<(), PolicyError> {
        if input.len() != self.input_size {
            return Err(PolicyError::InputLength { found: input.len(), expected: self.input_size });
        }
        let mut obs = std::mem::take(&mut self.input_f32);
        for (o, i) in obs.iter_mut().zip(input) {
            *o = *i as f32;
        }
        let mut out = [0.0f32; MAX_ACTIONS];
        let result = if self.output_size <= MAX_ACTIONS {
            self.run(&obs, &mut out[..self.output_size])
        } else {
            Err(PolicyError::OutputLength { found: MAX_ACTIONS, expected: self.output_size })
        };
        self.input_f32 = obs;
        result?;
        if output.len() != self.output_size {
            return Err(PolicyError::OutputLength { found: output.len(), expected: self.output_size });
        }
        for (o, v) in output.iter_mut().zip(&out) {
            *o = f64::from(*v);
        }
        Ok(())
    }

    /// Whether the AVX2+FMA kernel runs (else the portable one).
    pub fn uses_fma(&self) -> bool {
        self.fma
    }

    /// Runs the portable kernel even where AVX2+FMA exist (tests and benchmarks compare both).
    pub fn use_portable_kernel(&mut self) {
        self.fma = false;
    }
}

/// Largest action vector `run_f64` handles on the stack.
pub const MAX_ACTIONS: usize = 64;

fn broadcast(c: &[f32], width: usize) -> Result<Vec<f32>, String> {
    match c.len() {
        1 => Ok(vec![c[0]; width]),
        n if n == width => Ok(c.to_vec()),
        n => Err(format!("constant of {n} values cannot broadcast to width {width}")),
    }
}

/// A Gemm/MatMul weight as a row-major (outputs × inputs) matrix with alpha/beta folded in.
fn dense(dims: &[i64], w: &[f32], bias: Option<&[f32]>, trans_b: bool, alpha: f32, beta: f32, inputs: usize) -> Result<Step, String> {
    let [d0, d1] = dims else { return Err(format!("weight has dims {dims:?}, expected 2-D")) };
    let (rows, cols) = (*d0 as usize, *d1 as usize);
    // B is (K × N) without transB, (N × K) with it; K = inputs.
    let (k, n) = if trans_b { (cols, rows) } else { (rows, cols) };
    if k != inputs {
        return Err(format!("weight takes {k} inputs, the running tensor has {inputs}"));
    }
    let mut m = vec![0.0; n * k];
    for o in 0..n {
        for i in 0..k {
            let v = if trans_b { w[o * k + i] } else { w[i * n + o] };
            m[o * k + i] = alpha * v;
        }
    }
    let b = match bias {
        None => vec![0.0; n],
        Some(b) => broadcast(b, n)?.iter().map(|v| beta * v).collect(),
    };
    Ok(Step::Dense { w: m, b, inputs: k, outputs: n })
}

/// Folds constant element-wise steps into the adjacent dense layer: after it
/// (W' = diag(s)·W, b' = s∘b + t) or, for the first layer, before it (W' = W·diag(s), b' = b + W·t).
fn fold(steps: Vec<Step>) -> Vec<Step> {
    let mut out: Vec<Step> = Vec::with_capacity(steps.len());
    let mut pending: Option<(Vec<f32>, Vec<f32>)> = None; // affine before any dense
    for step in steps {
        match (step, out.last_mut()) {
            (Step::Affine { scale, shift }, Some(Step::Dense { w, b, inputs, .. })) => {
                for (o, (bo, (s, t))) in b.iter_mut().zip(scale.iter().zip(&shift)).enumerate() {
                    for v in &mut w[o * *inputs..(o + 1) * *inputs] {
                        *v *= s;
                    }
                    *bo = *bo * s + t;
                }
            }
            (Step::Affine { scale, shift }, None) => {
                pending = Some(match pending.take() {
                    None => (scale, shift),
                    Some((s0, t0)) => {
                        (s0.iter().zip(&scale).map(|(a, b)| a * b).collect(), t0.iter().zip(&scale).zip(&shift).map(|((t, s), u)| t * s + u).collect())
                    }
                });
            }
            (Step::Dense { mut w, mut b, inputs, outputs }, None) if pending.is_some() => {
                let (s, t) = pending.take().expect("checked");
                for o in 0..outputs {
                    let row = &mut w[o * inputs..(o + 1) * inputs];
                    b[o] += row.iter().zip(&t).map(|(w, t)| w * t).sum::<f32>();
                    for (v, s) in row.iter_mut().zip(&s) {
                        *v *= s;
                    }
                }
                out.push(Step::Dense { w, b, inputs, outputs });
            }
            (step, _) => {
                if let Some((scale, shift)) = pending.take() {
                    out.push(Step::Affine { scale, shift });
                }
                out.push(step);
            }
        }
    }
    if let Some((scale, shift)) = pending {
        out.push(Step::Affine { scale, shift });
    }
    out
}

mod kernel {
    //! y = W x + b. Eight independent accumulators per row let the compiler vectorise the
    //! dot product; on x86-64 with AVX2+FMA (detected at run time) the same loop is compiled
    //! with fused multiply-adds. Other machines use the portable loop.

    pub fn fma_available() -> bool {
        #[cfg(target_arch = "x86_64")]
        {
            std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            false
        }
    }

    pub fn dense(w: &[f32], b: &[f32], x: &[f32], y: &mut [f32], fma: bool) {
        #[cfg(target_arch = "x86_64")]
        if fma {
            // SAFETY: only called when the CPU reported AVX2 and FMA.
            unsafe { dense_fma(w, b, x, y) };
            return;
        }
        let _ = fma;
        dense_portable(w, b, x, y);
    }

    #[inline(always)]
    fn row_dot_plain(row: &[f32], x: &[f32]) -> f32 {
        let mut acc = [0.0f32; 8];
        let (rc, rr) = row.split_at(row.len() / 8 * 8);
        let (xc, xr) = x.split_at(rc.len());
        for (r, v) in rc.chunks_exact(8).zip(xc.chunks_exact(8)) {
            for l in 0..8 {
                acc[l] += r[l] * v[l];
            }
        }
        let tail: f32 = rr.iter().zip(xr).map(|(a, b)| a * b).sum();
        acc.iter().sum::<f32>() + tail
    }

    fn dense_portable(w: &[f32], b: &[f32], x: &[f32], y: &mut [f32]) {
        let k = x.len();
        for (o, yo) in y.iter_mut().enumerate() {
            *yo = b[o] + row_dot_plain(&w[o * k..(o + 1) * k], x);
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn dense_fma(w: &[f32], b: &[f32], x: &[f32], y: &mut [f32]) {
        let k = x.len();
        let body = k / 8 * 8;
        let (xc, xr) = x.split_at(body);
        // Four rows at a time: each 8-wide chunk of x is loaded once for four FMAs.
        let mut o = 0;
        while o + 4 <= y.len() {
            let rows: [&[f32]; 4] = std::array::from_fn(|r| &w[(o + r) * k..(o + r + 1) * k]);
            let mut acc = [[0.0f32; 8]; 4];
            for (c, v) in xc.chunks_exact(8).enumerate() {
                for r in 0..4 {
                    let row = &rows[r][c * 8..c * 8 + 8];
                    for l in 0..8 {
                        acc[r][l] = row[l].mul_add(v[l], acc[r][l]);
                    }
                }
            }
            for r in 0..4 {
                let tail: f32 = rows[r][body..].iter().zip(xr).map(|(a, b)| a * b).sum();
                y[o + r] = b[o + r] + acc[r].iter().sum::<f32>() + tail;
            }
            o += 4;
        }
        for o in o..y.len() {
            let row = &w[o * k..(o + 1) * k];
            let mut acc = [0.0f32; 8];
            for (r, v) in row[..body].chunks_exact(8).zip(xc.chunks_exact(8)) {
                for l in 0..8 {
                    acc[l] = r[l].mul_add(v[l], acc[l]);
                }
            }
            let tail: f32 = row[body..].iter().zip(xr).map(|(a, b)| a * b).sum();
            y[o] = b[o] + acc.iter().sum::<f32>() + tail;
        }
    }
}
