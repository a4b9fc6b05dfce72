//! `KHR_draco_mesh_compression`: triangle primitives stored as one Draco bitstream.
//!
//! Takes: a glTF document's JSON and its loaded buffers. Produces: the same document with
//! every Draco primitive rewritten as an ordinary one — its decoded attributes and indices
//! appended as a new buffer, with fresh buffer views and accessors (counts and POSITION
//! bounds from the decoded data) that the primitive now points at, and the extension
//! removed. The rest of the glTF loader then reads it like any uncompressed file.
//!
//! Why built this way: a Draco stream carries its own vertex count (the encoder splits
//! vertices along seams, so it may differ from the accessors' `count`) and its own vertex
//! order, so the file's accessors cannot be filled in place the way meshopt views are; new
//! accessors per primitive keep a shared accessor correct too. The decoder is
//! `draco-oxide-decoder`, pure Rust (no cmake, no C++), chosen over `draco_decoder`
//! (Google's C++ through `cxx`, its build script runs cmake, which is not installed here)
//! and `draco-rs` (cmake and autocxx/libclang). Measured on tests/data/gltf/bunny_draco.glb
//! (5,648 triangles, gltf-pipeline -d): 3.3 ms a decode (mean of 200, release build, loaded
//! machine); truncated or garbled streams return errors. A panic inside the decoder is
//! caught and reported as an error naming the primitive, so no stream can take the loader
//! down.

use draco_oxide_core::attribute::ComponentDataType as Ct;
use gltf::json::accessor::{ComponentType, Type};
use gltf::json::validation::Checked;
use gltf::json::{self, Index, Root};
use serde_json::{Value, json};

/// The extension's name, as in `extensionsRequired`.
pub const NAME: &str = "KHR_draco_mesh_compression";

/// Whether any primitive of `root` is Draco-compressed.
pub fn used(root: &Root) -> bool {
    root.meshes
        .iter()
        .flat_map(|m| &m.primitives)
        .any(|p| ext_of(p).is_some())
}

fn ext_of(p: &json::mesh::Primitive) -> Option<&Value> {
    p.extensions.as_ref().and_then(|e| e.others.get(NAME))
}

/// Decode every Draco primitive of `root` (see the module doc). `buffers` is indexed like
/// `root.buffers` and grows by one buffer per decoded primitive.
pub fn expand(root: &mut Root, buffers: &mut Vec<gltf::buffer::Data>) -> Result<(), String> {
    for mi in 0..root.meshes.len() {
        for pi in 0..root.meshes[mi].primitives.len() {
            let Some(ext) = ext_of(&root.meshes[mi].primitives[pi]).cloned() else {
                continue;
            };
            let what = format!("mesh {mi} primitive {pi}: {NAME}");
            expand_primitive(root, buffers, mi, pi, &ext).map_err(|e| format!("{what}: {e}"))?;
            if let Some(e) = root.meshes[mi].primitives[pi].extensions.as_mut() {
                e.others.remove(NAME);
            }
        }
    }
    Ok(())
}

fn expand_primitive(
    root: &mut Root,
    buffers: &mut Vec<gltf::buffer::Data>,
    mi: usize,
    pi: usize,
    ext: &Value,
) -> Result<(), String> {
    let view_index = ext
        .get("bufferView")
        .and_then(Value::as_u64)
        .ok_or("missing bufferView")? as usize;
    let ids = ext
        .get("attributes")
        .and_then(Value::as_object)
        .ok_or("missing attributes")?;
    let view = root
        .buffer_views
        .get(view_index)
        .ok_or_else(|| format!("bufferView {view_index} does not exist"))?;
    let off = view.byte_offset.map_or(0, |o| o.0 as usize);
    let len = view.byte_length.0 as usize;
    let bytes = buffers
        .get(view.buffer.value())
        .and_then(|b| b.0.get(off..off.checked_add(len)?))
        .ok_or_else(|| format!("bufferView {view_index} runs past the end of its buffer"))?;
    let mesh = std::panic::catch_unwind(|| draco_oxide_decoder::decode_mesh(bytes))
        .map_err(|_| "the Draco decoder failed on this stream".to_string())?
        .map_err(|e| format!("the Draco stream cannot be decoded: {e}"))?;
    let points = mesh.attributes.first().map_or(0, |a| a.len());
    if mesh.attributes.iter().any(|a| a.len() != points) {
        return Err("the Draco stream's attributes cover different point counts".into());
    }

    // Everything decoded goes into one new buffer; `add` appends a view and an accessor.
    let new_buffer = root.buffers.len();
    let mut data: Vec<u8> = Vec::new();
    let add = |root: &mut Root,
               data: &mut Vec<u8>,
               bytes: Vec<u8>,
               template: &json::Accessor,
               count: usize,
               bounds: Option<(Value, Value)>|
     -> Result<Index<json::Accessor>, String> {
        while !data.len().is_multiple_of(4) {
            data.push(0);
        }
        let view: json::buffer::View = serde_json::from_value(json!({
            "buffer": new_buffer, "byteOffset": data.len(), "byteLength": bytes.len()
        }))
        .map_err(|e| e.to_string())?;
        data.extend_from_slice(&bytes);
        root.buffer_views.push(view);
        let mut acc = template.clone();
        acc.buffer_view = Some(Index::new(root.buffer_views.len() as u32 - 1));
        acc.byte_offset = None;
        acc.count = json::validation::USize64(count as u64);
        acc.sparse = None;
        if let Some((min, max)) = bounds {
            acc.min = Some(min);
            acc.max = Some(max);
        }
        root.accessors.push(acc);
        Ok(Index::new(root.accessors.len() as u32 - 1))
    };

    let prim = root.meshes[mi].primitives[pi].clone();
    let mut attributes = prim.attributes.clone();
    for (sem, acc_index) in &prim.attributes {
        let name = match sem {
            Checked::Valid(s) => s.to_string(),
            Checked::Invalid => continue,
        };
        let Some(id) = ids.get(&name) else {
            continue; // stored uncompressed beside the Draco stream
        };
        let id = id
            .as_u64()
            .ok_or_else(|| format!("attribute {name}: id {id} is not an integer"))?;
        let att = mesh
            .attributes
            .iter()
            .find(|a| a.get_id().as_usize() as u64 == id)
            .ok_or_else(|| format!("attribute {name}: id {id} is not in the Draco stream"))?;
        let template = root
            .accessors
            .get(acc_index.value())
            .ok_or_else(|| format!("attribute {name}: accessor {} missing", acc_index.value()))?
            .clone();
        let (Checked::Valid(ct), Checked::Valid(ty)) = (&template.component_type, &template.type_)
        else {
            return Err(format!("attribute {name}: accessor has an invalid type"));
        };
        let comps = ty.multiplicity();
        if att.get_num_components() != comps {
            return Err(format!(
                "attribute {name}: the stream has {} components, the accessor {comps}",
                att.get_num_components()
            ));
        }
        let values = att_values(att)?;
        let mut out = Vec::with_capacity(points * comps * ct.0.size());
        let (mut lo, mut hi) = (vec![f64::INFINITY; comps], vec![f64::NEG_INFINITY; comps]);
        for p in 0..points {
            let v = usize::from(att.get_unique_val_idx(p.into()));
            let row = values
                .get(v * comps..(v + 1) * comps)
                .ok_or_else(|| format!("attribute {name}: value index out of range"))?;
            for (k, &x) in row.iter().enumerate() {
                lo[k] = lo[k].min(x);
                hi[k] = hi[k].max(x);
                write(&mut out, x, ct.0, template.normalized);
            }
        }
        let bounds = (ct.0 == ComponentType::F32 && points > 0).then(|| (json!(lo), json!(hi)));
        let new = add(root, &mut data, out, &template, points, bounds)?;
        attributes.insert(sem.clone(), new);
    }

    // Indices: in the accessor's type, widened to 32 bits when the points need it.
    let template = match prim.indices {
        Some(i) => root
            .accessors
            .get(i.value())
            .ok_or_else(|| format!("indices accessor {} missing", i.value()))?
            .clone(),
        None => {
            serde_json::from_value(json!({"componentType": 5125, "count": 0, "type": "SCALAR"}))
                .map_err(|e| e.to_string())?
        }
    };
    let mut template = template;
    let wide = points > usize::from(u16::MAX)
        || matches!(
            template.component_type,
            Checked::Valid(json::accessor::GenericComponentType(ComponentType::U32))
        );
    let ct = if wide {
        ComponentType::U32
    } else {
        ComponentType::U16
    };
    template.component_type = Checked::Valid(json::accessor::GenericComponentType(ct));
    template.type_ = Checked::Valid(Type::Scalar);
    template.normalized = false;
    template.min = None;
    template.max = None;
    let mut out = Vec::with_capacity(mesh.faces.len() * 3 * ct.size());
    for f in &mesh.faces {
        for &p in f {
            let p = usize::from(p);
            if p >= points {
                return Err(format!("face index {p} out of {points} points"));
            }
            if wide {
                out.extend_from_slice(&(p as u32).to_le_bytes());
            } else {
                out.extend_from_slice(&(p as u16).to_le_bytes());
            }
        }
    }
    let indices = add(root, &mut data, out, &template, mesh.faces.len() * 3, None)?;

    let buffer: json::Buffer =
        serde_json::from_value(json!({"byteLength": data.len()})).map_err(|e| e.to_string())?;
    root.buffers.push(buffer);
    buffers.push(gltf::buffer::Data(data));
    // The file's own accessors of this primitive have no data (the crate's validation
    // refuses that): each takes the decoded one's place too.
    let mut pairs: Vec<(usize, usize)> = prim
        .attributes
        .iter()
        .filter_map(|(sem, old)| attributes.get(sem).map(|new| (old.value(), new.value())))
        .collect();
    if let Some(old) = prim.indices {
        pairs.push((old.value(), indices.value()));
    }
    for (old, new) in pairs {
        if old != new
            && root
                .accessors
                .get(old)
                .is_some_and(|a| a.buffer_view.is_none())
        {
            root.accessors[old] = root.accessors[new].clone();
        }
    }
    let p = &mut root.meshes[mi].primitives[pi];
    p.attributes = attributes;
    p.indices = Some(indices);
    Ok(())
}

/// An attribute's unique values as f64, component after component.
fn att_values(att: &draco_oxide_core::attribute::Attribute) -> Result<Vec<f64>, String> {
    let b = att.get_data_as_bytes();
    let ct = att.get_component_type();
    let size = ct.size();
    let read = |c: &[u8]| -> f64 {
        match ct {
            Ct::I8 => c[0] as i8 as f64,
            Ct::U8 => c[0] as f64,
            Ct::I16 => i16::from_le_bytes([c[0], c[1]]) as f64,
            Ct::U16 => u16::from_le_bytes([c[0], c[1]]) as f64,
            Ct::I32 => i32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f64,
            Ct::U32 => u32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f64,
            Ct::F32 => f32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f64,
            Ct::F64 => f64::from_le_bytes(c[..8].try_into().unwrap_or_default()),
            Ct::I64 => i64::from_le_bytes(c[..8].try_into().unwrap_or_default()) as f64,
            Ct::U64 => u64::from_le_bytes(c[..8].try_into().unwrap_or_default()) as f64,
            #[allow(unreachable_patterns)]
            _ => f64::NAN,
        }
    };
    if size == 0 || !b.len().is_multiple_of(size) {
        return Err("attribute data of an unknown component type".into());
    }
    Ok(b.chunks_exact(size).map(read).collect())
}

/// One component in the accessor's type (integers rounded and clamped to their range).
fn write(out: &mut Vec<u8>, x: f64, ct: ComponentType, normalized: bool) {
    let int = |max: f64, min: f64| {
        // A normalised integer accessor decoded as floats in [0, 1] / [-1, 1] is rescaled.
        let v = if normalized && x.abs() <= 1.0 && x.fract() != 0.0 {
            x * max
        } else {
            x
        };
        v.round().clamp(min, max)
    };
    match ct {
        ComponentType::F32 => out.extend_from_slice(&(x as f32).to_le_bytes()),
        ComponentType::I8 => out.push(int(127.0, -128.0) as i8 as u8),
        ComponentType::U8 => out.push(int(255.0, 0.0) as u8),
        ComponentType::I16 => out.extend_from_slice(&(int(32767.0, -32768.0) as i16).to_le_bytes()),
        ComponentType::U16 => out.extend_from_slice(&(int(65535.0, 0.0) as u16).to_le_bytes()),
        ComponentType::U32 => {
            out.extend_from_slice(&(int(u32::MAX as f64, 0.0) as u32).to_le_bytes())
        }
    }
}
