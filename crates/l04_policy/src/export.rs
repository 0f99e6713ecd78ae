//! Writing an MLP policy as ONNX, in the graph form the loader reads (and onnxruntime runs):
//! `obs → Sub(mean) → Div(std) → Gemm(W, b, transB=1) → Elu → … → Gemm → action`, opset 13,
//! with the contract metadata of params/. The trainer exports through this; the policy node
//! loads the file unchanged.

use std::collections::BTreeMap;

use prost::Message;

use crate::onnx::{
    ATTRIBUTE_FLOAT, ATTRIBUTE_INT, AttributeProto, DATA_TYPE_FLOAT, Dimension, GraphProto, ModelProto, NodeProto, OperatorSetIdProto, StringStringEntryProto,
    TensorProto, TensorShapeProto, TensorTypeProto, TypeProto, ValueInfoProto,
};

/// One dense layer, `y = W x + b`, `W` row-major `[outputs][inputs]` (PyTorch's layout).
#[derive(Clone, Debug, PartialEq)]
pub struct DenseLayer {
    pub inputs: usize,
    pub outputs: usize,
    pub weight: Vec<f32>,
    pub bias: Vec<f32>,
}

/// What to write.
pub struct MlpExport<'a> {
    pub layers: &'a [DenseLayer],
    /// ELU's alpha between the layers (none after the last).
    pub elu_alpha: f32,
    /// Observation normalisation baked in front: `(x − mean) / std`.
    pub normalize: Option<(&'a [f32], &'a [f32])>,
    pub metadata: &'a BTreeMap<String, String>,
    pub producer: &'a str,
}

fn tensor(name: &str, dims: &[usize], values: &[f32]) -> TensorProto {
    TensorProto {
        name: name.to_owned(),
        dims: dims.iter().map(|&d| d as i64).collect(),
        data_type: DATA_TYPE_FLOAT,
        float_data: values.to_vec(),
        ..TensorProto::default()
    }
}

fn io(name: &str, width: usize) -> ValueInfoProto {
    let dim = |v: Option<i64>, p: Option<&str>| Dimension { dim_value: v, dim_param: p.map(str::to_owned) };
    ValueInfoProto {
        name: name.to_owned(),
        r#type: Some(TypeProto {
            tensor_type: Some(TensorTypeProto {
                elem_type: DATA_TYPE_FLOAT,
                shape: Some(TensorShapeProto { dim: vec![dim(None, Some("batch")), dim(Some(width as i64), None)] }),
            }),
        }),
    }
}

fn node(op: &str, name: &str, inputs: &[&str], output: &str, attribute: Vec<AttributeProto>) -> NodeProto {
    NodeProto {
        input: inputs.iter().map(|s| (*s).to_owned()).collect(),
        output: vec![output.to_owned()],
        name: name.to_owned(),
        op_type: op.to_owned(),
        attribute,
        domain: String::new(),
    }
}

/// The ONNX bytes of `export`. Panics if the layers do not chain (a programming error).
pub fn mlp_to_onnx(export: &MlpExport<'_>) -> Vec<u8> {
    let layers = export.layers;
    assert!(!layers.is_empty() && layers.windows(2).all(|w| w[0].outputs == w[1].inputs), "layers must chain");
    let (n_in, n_out) = (layers[0].inputs, layers[layers.len() - 1].outputs);
    let mut nodes = Vec::new();
    let mut init = Vec::new();
    let mut current = "obs".to_owned();
    if let Some((mean, std)) = export.normalize {
        assert!(mean.len() == n_in && std.len() == n_in, "normalisation has the input's width");
        init.push(tensor("obs_mean", &[n_in], mean));
        init.push(tensor("obs_std", &[n_in], std));
        nodes.push(node("Sub", "normalize_sub", &[&current, "obs_mean"], "obs_centred", vec![]));
        nodes.push(node("Div", "normalize_div", &["obs_centred", "obs_std"], "obs_normalized", vec![]));
        current = "obs_normalized".into();
    }
    for (k, l) in layers.iter().enumerate() {
        assert!(l.weight.len() == l.inputs * l.outputs && l.bias.len() == l.outputs, "layer {k} sizes");
        let (w, b) = (format!("w{k}"), format!("b{k}"));
        init.push(tensor(&w, &[l.outputs, l.inputs], &l.weight));
        init.push(tensor(&b, &[l.outputs], &l.bias));
        let last = k + 1 == layers.len();
        let out = if last { "action".to_owned() } else { format!("h{k}") };
        let trans_b = AttributeProto { name: "transB".into(), i: 1, r#type: ATTRIBUTE_INT, ..AttributeProto::default() };
        nodes.push(node("Gemm", &format!("gemm{k}"), &[&current, &w, &b], &out, vec![trans_b]));
        current = out;
        if !last {
            let out = format!("a{k}");
            let alpha = AttributeProto { name: "alpha".into(), f: export.elu_alpha, r#type: ATTRIBUTE_FLOAT, ..AttributeProto::default() };
            nodes.push(node("Elu", &format!("elu{k}"), &[&current], &out, vec![alpha]));
            current = out;
        }
    }
    let model = ModelProto {
        ir_version: 8,
        producer_name: export.producer.to_owned(),
        producer_version: env!("CARGO_PKG_VERSION").to_owned(),
        graph: Some(GraphProto { node: nodes, name: "l04_policy".into(), initializer: init, input: vec![io("obs", n_in)], output: vec![io("action", n_out)] }),
        opset_import: vec![OperatorSetIdProto { domain: String::new(), version: 13 }],
        metadata_props: export.metadata.iter().map(|(k, v)| StringStringEntryProto { key: k.clone(), value: v.clone() }).collect(),
    };
    model.encode_to_vec()
}

/// An exported MLP read back: what [`mlp_to_onnx`] was given (owned). The trainer starts a
/// fine-tune from it.
#[derive(Clone, Debug, PartialEq)]
pub struct MlpParts {
    pub layers: Vec<DenseLayer>,
    pub elu_alpha: f32,
    /// `(mean, std)` of the baked-in observation normalisation.
    pub normalize: Option<(Vec<f32>, Vec<f32>)>,
    pub metadata: BTreeMap<String, String>,
    pub producer: String,
}

/// Reads back a file [`mlp_to_onnx`] wrote, exactly: the parts are accepted only if
/// writing them again gives the same bytes, so another graph (or a hand-edited one) is
/// refused rather than half-read.
pub fn onnx_to_mlp(bytes: &[u8]) -> Result<MlpParts, String> {
    let model = ModelProto::decode(bytes).map_err(|e| format!("not an ONNX model: {e}"))?;
    let graph = model.graph.as_ref().ok_or("no graph")?;
    let init = |name: &str| graph.initializer.iter().find(|t| t.name == name);
    let values = |t: &TensorProto| crate::mlp::tensor_values(t).map_err(|e| e.to_string());
    let mut layers = Vec::new();
    while let (Some(w), Some(b)) = (init(&format!("w{}", layers.len())), init(&format!("b{}", layers.len()))) {
        let [outputs, inputs] = w.dims[..] else { return Err(format!("{}: dims {:?} are not [outputs, inputs]", w.name, w.dims)) };
        layers.push(DenseLayer { inputs: inputs as usize, outputs: outputs as usize, weight: values(w)?, bias: values(b)? });
    }
    let normalize = match (init("obs_mean"), init("obs_std")) {
        (Some(m), Some(s)) => Some((values(m)?, values(s)?)),
        _ => None,
    };
    let elu_alpha = graph.node.iter().find(|n| n.op_type == "Elu").and_then(|n| n.attribute.iter().find(|a| a.name == "alpha")).map_or(1.0, |a| a.f);
    let metadata: BTreeMap<String, String> = model.metadata_props.iter().map(|p| (p.key.clone(), p.value.clone())).collect();
    let chains = !layers.is_empty() && layers.windows(2).all(|w| w[0].outputs == w[1].inputs);
    let sized = layers.iter().all(|l| l.weight.len() == l.inputs * l.outputs && l.bias.len() == l.outputs)
        && normalize.as_ref().is_none_or(|(m, s)| m.len() == layers[0].inputs && s.len() == layers[0].inputs);
    if !chains || !sized {
        return Err("the layers do not chain: not a model this exporter wrote".into());
    }
    let parts = MlpParts { layers, elu_alpha, normalize, metadata, producer: model.producer_name.clone() };
    let again = parts.to_onnx();
    let versionless = |m: &ModelProto| ModelProto { producer_version: String::new(), ..m.clone() };
    let written = ModelProto::decode(again.as_slice()).map_err(|e| e.to_string())?;
    if versionless(&written) != versionless(&model) {
        return Err("the graph is not the one this exporter writes (normalise, Gemm, Elu, ..., Gemm)".into());
    }
    Ok(parts)
}

impl MlpParts {
    /// The ONNX bytes of these parts ([`mlp_to_onnx`]).
    pub fn to_onnx(&self) -> Vec<u8> {
        mlp_to_onnx(&MlpExport {
            layers: &self.layers,
            elu_alpha: self.elu_alpha,
            normalize: self.normalize.as_ref().map(|(m, s)| (m.as_slice(), s.as_slice())),
            metadata: &self.metadata,
            producer: &self.producer,
        })
    }

    /// The same function with the observation normalisation folded into the first layer
    /// (`W/std`, `b − W·mean/std`): no separate normaliser.
    pub fn folded(&self) -> MlpParts {
        let mut parts = self.clone();
        if let Some((mean, std)) = parts.normalize.take() {
            let l = &mut parts.layers[0];
            for o in 0..l.outputs {
                let row = &mut l.weight[o * l.inputs..(o + 1) * l.inputs];
                for ((w, m), s) in row.iter_mut().zip(&mean).zip(&std) {
                    *w /= s;
                    l.bias[o] -= *w * m;
                }
            }
        }
        parts
    }
}

/// The average of exports of one training run (stochastic weight averaging: the late
/// exports of a run swing around a common point): each folded ([`MlpParts::folded`]), then
/// every weight and bias averaged. They must have one shape, activation and contract (the
/// `l04.` metadata); the result keeps the last one's metadata and producer.
pub fn average(models: &[MlpParts]) -> Result<MlpParts, String> {
    let (first, last) = match models {
        [] => return Err("nothing to average".into()),
        [first, .., last] => (first, last),
        [only] => (only, only),
    };
    let contract = |m: &MlpParts| m.metadata.iter().filter(|(k, _)| k.starts_with("l04.")).map(|(k, v)| (k.clone(), v.clone())).collect::<Vec<_>>();
    let shape = |m: &MlpParts| m.layers.iter().map(|l| (l.inputs, l.outputs)).collect::<Vec<_>>();
    for (k, m) in models.iter().enumerate() {
        if shape(m) != shape(first) || m.elu_alpha != first.elu_alpha {
            return Err(format!("model {k}: layers {:?} (ELU alpha {}), model 0: {:?} ({})", shape(m), m.elu_alpha, shape(first), first.elu_alpha));
        }
        if contract(m) != contract(first) {
            return Err(format!("model {k}: another contract (l04. metadata) than model 0"));
        }
    }
    let folded: Vec<MlpParts> = models.iter().map(MlpParts::folded).collect();
    let n = folded.len() as f32;
    let mean_of = |pick: &dyn Fn(&MlpParts) -> &[f32]| -> Vec<f32> {
        let mut sum = vec![0.0f32; pick(&folded[0]).len()];
        for m in &folded {
            sum.iter_mut().zip(pick(m)).for_each(|(s, v)| *s += v);
        }
        sum.iter_mut().for_each(|s| *s /= n);
        sum
    };
    let layers = (0..first.layers.len())
        .map(|k| DenseLayer { weight: mean_of(&|m| &m.layers[k].weight), bias: mean_of(&|m| &m.layers[k].bias), ..first.layers[k].clone() })
        .collect();
    Ok(MlpParts { layers, elu_alpha: first.elu_alpha, normalize: None, metadata: last.metadata.clone(), producer: last.producer.clone() })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Mlp;

    fn layer(inputs: usize, outputs: usize, seed: u32) -> DenseLayer {
        // A small deterministic pseudo-random fill (no rng dependency here).
        let v = |k: usize| ((k as u32).wrapping_mul(2654435761).wrapping_add(seed) % 1000) as f32 / 1000.0 - 0.5;
        DenseLayer { inputs, outputs, weight: (0..inputs * outputs).map(v).collect(), bias: (0..outputs).map(|k| v(k + 7777)).collect() }
    }

    #[test]
    fn an_exported_mlp_loads_and_computes_what_its_layers_say() {
        let layers = [layer(5, 8, 1), layer(8, 8, 2), layer(8, 3, 3)];
        let (mean, std) = ([0.1f32, -0.2, 0.3, 0.0, 1.0], [1.0f32, 2.0, 0.5, 1.0, 4.0]);
        let mut meta = BTreeMap::new();
        meta.insert("l04.contract_version".to_owned(), "1".to_owned());
        let bytes = mlp_to_onnx(&MlpExport { layers: &layers, elu_alpha: 1.0, normalize: Some((&mean, &std)), metadata: &meta, producer: "test" });
        let mut mlp = Mlp::from_bytes(&bytes).unwrap();
        assert_eq!((mlp.input_size, mlp.output_size), (5, 3));
        assert_eq!(mlp.metadata.get("l04.contract_version").map(String::as_str), Some("1"));
        let x = [0.4f64, -1.0, 0.25, 2.0, -3.0];
        // The reference, in f64, straight from the layers.
        let mut h: Vec<f64> = x.iter().zip(mean.iter().zip(&std)).map(|(x, (m, s))| (x - f64::from(*m)) / f64::from(*s)).collect();
        for (k, l) in layers.iter().enumerate() {
            let mut y: Vec<f64> =
                (0..l.outputs).map(|o| f64::from(l.bias[o]) + (0..l.inputs).map(|i| f64::from(l.weight[o * l.inputs + i]) * h[i]).sum::<f64>()).collect();
            if k + 1 < layers.len() {
                y.iter_mut().for_each(|v| *v = if *v > 0.0 { *v } else { v.exp() - 1.0 });
            }
            h = y;
        }
        let mut out = [0.0f64; 3];
        mlp.run_f64(&x, &mut out).unwrap();
        for (a, b) in out.iter().zip(&h) {
            assert!((a - b).abs() < 1e-4, "{out:?} vs {h:?}");
        }
    }

    #[test]
    fn an_exported_mlp_reads_back_as_its_parts_and_another_graph_is_refused() {
        let layers = vec![layer(5, 8, 1), layer(8, 3, 3)];
        let (mean, std) = (vec![0.1f32, -0.2, 0.3, 0.0, 1.0], vec![1.0f32, 2.0, 0.5, 1.0, 4.0]);
        let mut meta = BTreeMap::new();
        meta.insert("l04.contract_version".to_owned(), "1".to_owned());
        let bytes = mlp_to_onnx(&MlpExport { layers: &layers, elu_alpha: 0.5, normalize: Some((&mean, &std)), metadata: &meta, producer: "test" });
        let parts = onnx_to_mlp(&bytes).unwrap();
        assert_eq!(parts, MlpParts { layers: layers.clone(), elu_alpha: 0.5, normalize: Some((mean, std)), metadata: meta.clone(), producer: "test".into() });
        // One node more (a Relu at the end) is not this exporter's graph.
        let mut model = ModelProto::decode(bytes.as_slice()).unwrap();
        let graph = model.graph.as_mut().unwrap();
        graph.node.last_mut().unwrap().output = vec!["pre".into()];
        graph.node.push(node("Relu", "relu", &["pre"], "action", vec![]));
        assert!(onnx_to_mlp(&model.encode_to_vec()).unwrap_err().contains("not the one this exporter writes"));
        assert!(onnx_to_mlp(b"not onnx").is_err());
    }

    fn outputs(parts: &MlpParts, x: &[f64]) -> Vec<f64> {
        let mut mlp = Mlp::from_bytes(&parts.to_onnx()).unwrap();
        let mut out = vec![0.0; mlp.output_size];
        mlp.run_f64(x, &mut out).unwrap();
        out
    }

    #[test]
    fn folding_keeps_the_function_and_an_average_is_the_weights_mean() {
        let meta: BTreeMap<String, String> = [("l04.contract_version".to_owned(), "1".to_owned())].into();
        let parts = |seed: u32, mean: Vec<f32>, std: Vec<f32>| MlpParts {
            layers: vec![layer(4, 6, seed), layer(6, 2, seed + 1)],
            elu_alpha: 1.0,
            normalize: Some((mean, std)),
            metadata: meta.clone(),
            producer: "test".into(),
        };
        let a = parts(1, vec![0.1, -0.2, 0.3, 0.0], vec![1.0, 2.0, 0.5, 4.0]);
        let x = [0.4, -1.0, 0.25, 2.0];
        let close = |p: &[f64], q: &[f64]| p.iter().zip(q).all(|(p, q)| (p - q).abs() < 1e-5);
        assert!(close(&outputs(&a.folded(), &x), &outputs(&a, &x)), "folding changed the function");
        // One function under two normalisers averages to itself.
        let mut b = a.folded();
        b.normalize = Some((vec![0.0; 4], vec![1.0; 4]));
        let same = average(&[a.clone(), b]).unwrap();
        assert!(close(&outputs(&same, &x), &outputs(&a, &x)));
        // Two different networks: each folded weight is the mean of theirs.
        let c = parts(5, vec![0.0, 0.5, -0.5, 1.0], vec![0.5, 1.0, 1.0, 2.0]);
        let avg = average(&[a.clone(), c.clone()]).unwrap();
        let (fa, fc) = (a.folded(), c.folded());
        for k in 0..2 {
            for (i, w) in avg.layers[k].weight.iter().enumerate() {
                assert!((w - (fa.layers[k].weight[i] + fc.layers[k].weight[i]) / 2.0).abs() < 1e-6);
            }
        }
        assert!(!close(&outputs(&avg, &x), &outputs(&a, &x)), "the average must differ from either");
        // Another contract or shape is refused.
        let mut other = c.clone();
        other.metadata.insert("l04.contract_version".into(), "2".into());
        assert!(average(&[a.clone(), other]).unwrap_err().contains("contract"));
        let mut wide = c;
        wide.layers = vec![layer(4, 8, 5), layer(8, 2, 6)];
        assert!(average(&[a, wide]).is_err());
        assert!(average(&[]).is_err());
    }
}
