//! The generator's ONNX graph rewritten so that tract-pulse can stream it along time.
//!
//! Two of the official network's operations need the whole sequence and do not pulse:
//! - reflect padding along time (the music encoder's 3×3 convolutions, the TCN's dilated ones)
//!   becomes zero padding along time; any padding along other axes (frequency) stays reflect, in
//!   a Pad of its own, since tract-pulse pads the streaming axis only;
//! - the TCN's average pool padded along time (`count_include_pad = 1`) becomes a zero Pad
//!   followed by the same pool unpadded, which is the same computation.
//!
//! Only frames within a receptive field of the start or the end of a stream differ from the
//! offline model; every interior frame is the same.

use tract_onnx::pb;

/// The time axis of every tensor the rewritten operations see: (N, C, T[, F]).
const TIME_AXIS: usize = 2;

/// What the rewrite changed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Rewrites {
    /// Reflect pads along time made zero pads.
    pub reflect_pads: usize,
    /// Padded average pools split into a pad and a pool.
    pub average_pools: usize,
}

/// Rewrites `model` in place; fails on a graph whose pads it cannot read.
pub fn make_pulsable(model: &mut pb::ModelProto) -> Result<Rewrites, String> {
    let graph = model
        .graph
        .as_mut()
        .ok_or_else(|| "the model has no graph".to_string())?;
    let mut rewrites = Rewrites::default();
    let mut nodes = Vec::with_capacity(graph.node.len() + 32);
    let mut fresh = 0usize;
    let mut name = |hint: &str| {
        fresh += 1;
        format!("pulsable.{hint}.{fresh}")
    };
    for mut node in std::mem::take(&mut graph.node) {
        match node.op_type.as_str() {
            "Pad" if string_attribute(&node, "mode") == Some("reflect") => {
                let pads_name = node
                    .input
                    .get(1)
                    .ok_or_else(|| format!("Pad {} has no pads input", node.name))?
                    .clone();
                let pads = int64_initializer(graph, &pads_name).ok_or_else(|| {
                    format!("Pad {}: pads {pads_name} are not a constant", node.name)
                })?;
                let rank = pads.len() / 2;
                if rank <= TIME_AXIS {
                    nodes.push(node);
                    continue;
                }
                let (begin, end) = (pads[TIME_AXIS], pads[rank + TIME_AXIS]);
                if begin == 0 && end == 0 {
                    nodes.push(node);
                    continue;
                }
                let mut other = pads.clone();
                other[TIME_AXIS] = 0;
                other[rank + TIME_AXIS] = 0;
                let mut time = vec![0i64; 2 * rank];
                time[TIME_AXIS] = begin;
                time[rank + TIME_AXIS] = end;
                let output = node.output.first().cloned().unwrap_or_default();
                let mut input = node.input[0].clone();
                if other.iter().any(|&p| p != 0) {
                    // Reflect along the other axes first, in a Pad of its own.
                    let pads_other = name("pads");
                    graph.initializer.push(int64_tensor(&pads_other, &other));
                    let reflected = name("reflect");
                    node.input[1] = pads_other;
                    node.output = vec![reflected.clone()];
                    nodes.push(node);
                    input = reflected;
                }
                let pads_time = name("pads");
                graph.initializer.push(int64_tensor(&pads_time, &time));
                nodes.push(zero_pad(&name("zero_pad"), &input, &pads_time, &output));
                rewrites.reflect_pads += 1;
            }
            "AveragePool" => {
                let pads = ints_attribute(&node, "pads").unwrap_or_default();
                if pads.iter().all(|&p| p == 0) {
                    nodes.push(node);
                    continue;
                }
                if int_attribute(&node, "count_include_pad") != Some(1) {
                    return Err(format!(
                        "AveragePool {} excludes its padding from the average: splitting it would change the result",
                        node.name
                    ));
                }
                // ONNX pool pads are (spatial begins…, spatial ends…); spatial axes start at 2.
                let spatial = pads.len() / 2;
                let rank = spatial + 2;
                let mut full = vec![0i64; 2 * rank];
                for s in 0..spatial {
                    full[2 + s] = pads[s];
                    full[rank + 2 + s] = pads[spatial + s];
                }
                let pads_name = name("pads");
                graph.initializer.push(int64_tensor(&pads_name, &full));
                let padded = name("pool_pad");
                nodes.push(zero_pad(
                    &name("zero_pad"),
                    &node.input[0],
                    &pads_name,
                    &padded,
                ));
                node.input[0] = padded;
                for a in &mut node.attribute {
                    if a.name == "pads" {
                        a.ints = vec![0; pads.len()];
                    }
                }
                nodes.push(node);
                rewrites.average_pools += 1;
            }
            _ => nodes.push(node),
        }
    }
    graph.node = nodes;
    Ok(rewrites)
}

fn zero_pad(name: &str, input: &str, pads: &str, output: &str) -> pb::NodeProto {
    pb::NodeProto {
        name: name.to_string(),
        op_type: "Pad".into(),
        input: vec![input.to_string(), pads.to_string()],
        output: vec![output.to_string()],
        attribute: vec![pb::AttributeProto {
            name: "mode".into(),
            r#type: pb::attribute_proto::AttributeType::String as i32,
            s: b"constant".to_vec(),
            ..Default::default()
        }],
        ..Default::default()
    }
}

fn int64_tensor(name: &str, values: &[i64]) -> pb::TensorProto {
    pb::TensorProto {
        name: name.to_string(),
        dims: vec![values.len() as i64],
        data_type: pb::tensor_proto::DataType::Int64 as i32,
        raw_data: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        ..Default::default()
    }
}

fn int64_initializer(graph: &pb::GraphProto, name: &str) -> Option<Vec<i64>> {
    let t = graph.initializer.iter().find(|t| t.name == name)?;
    if t.data_type != pb::tensor_proto::DataType::Int64 as i32 {
        return None;
    }
    if !t.int64_data.is_empty() {
        return Some(t.int64_data.clone());
    }
    (t.raw_data.len() % 8 == 0).then(|| {
        t.raw_data
            .chunks_exact(8)
            .map(|b| i64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]))
            .collect()
    })
}

fn string_attribute<'a>(node: &'a pb::NodeProto, name: &str) -> Option<&'a str> {
    node.attribute
        .iter()
        .find(|a| a.name == name)
        .and_then(|a| std::str::from_utf8(&a.s).ok())
}

fn ints_attribute(node: &pb::NodeProto, name: &str) -> Option<Vec<i64>> {
    node.attribute
        .iter()
        .find(|a| a.name == name)
        .map(|a| a.ints.clone())
}

fn int_attribute(node: &pb::NodeProto, name: &str) -> Option<i64> {
    node.attribute.iter().find(|a| a.name == name).map(|a| a.i)
}

/// The generator split at the noise branch: tract-pulse 0.23.10 misstates the delay of strided
/// transposed convolutions (the first of the noise branch's four reports 13 frames where its
/// output is 1 late), so the pulsed graph would join the noise codes to the music codes out of
/// step. The branch is instead run on whole windows of noise, and the rest is pulsed.
#[derive(Clone, Debug)]
pub struct SplitGenerator {
    /// Everything but the noise branch: inputs `mel` and the noise codes.
    pub main: pb::ModelProto,
    /// The noise branch alone: input `noise`, output the noise codes.
    pub noise_branch: pb::ModelProto,
    /// The name of the noise codes' tensor (the main graph's second input).
    pub codes: String,
}

/// Splits `model` (inputs `mel`, `noise`) where the tensors computed from `noise` alone meet
/// the rest.
pub fn split_noise_branch(model: &pb::ModelProto) -> Result<SplitGenerator, String> {
    let graph = model
        .graph
        .as_ref()
        .ok_or_else(|| "the model has no graph".to_string())?;
    let constants: std::collections::HashSet<&str> =
        graph.initializer.iter().map(|t| t.name.as_str()).collect();
    let mut from_noise: std::collections::HashSet<String> = ["noise".to_string()].into();
    let mut codes = Vec::new();
    let mut branch_nodes = Vec::new();
    for (index, node) in graph.node.iter().enumerate() {
        let inputs: Vec<&str> = node
            .input
            .iter()
            .map(String::as_str)
            .filter(|i| !i.is_empty())
            .collect();
        let noisy = inputs.iter().filter(|i| from_noise.contains(**i)).count();
        let constant = inputs.iter().filter(|i| constants.contains(**i)).count();
        if noisy == 0 {
            continue;
        }
        if noisy + constant == inputs.len() {
            from_noise.extend(node.output.iter().cloned());
            branch_nodes.push(index);
        } else {
            codes.extend(
                inputs
                    .iter()
                    .filter(|i| from_noise.contains(**i))
                    .map(|i| i.to_string()),
            );
        }
    }
    codes.dedup();
    let [codes] = codes.as_slice() else {
        return Err(format!(
            "expected the noise branch to join the rest once, found {} joins",
            codes.len()
        ));
    };
    let mut main = model.clone();
    let mut noise_branch = model.clone();
    if let (Some(m), Some(n)) = (main.graph.as_mut(), noise_branch.graph.as_mut()) {
        m.node = graph
            .node
            .iter()
            .enumerate()
            .filter(|(i, _)| !branch_nodes.contains(i))
            .map(|(_, node)| node.clone())
            .collect();
        for input in &mut m.input {
            if input.name == "noise" {
                // Element type only: the shape is set on the loaded model.
                input.name = codes.clone();
                if let Some(pb::type_proto::Value::TensorType(t)) =
                    input.r#type.as_mut().and_then(|t| t.value.as_mut())
                {
                    t.shape = None;
                }
            }
        }
        n.node = branch_nodes
            .iter()
            .map(|&i| graph.node[i].clone())
            .collect();
        n.input.retain(|i| i.name == "noise");
        n.output = vec![pb::ValueInfoProto {
            name: codes.clone(),
            ..Default::default()
        }];
    }
    Ok(SplitGenerator {
        main,
        noise_branch,
        codes: codes.clone(),
    })
}
