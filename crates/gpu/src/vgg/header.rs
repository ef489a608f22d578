//! What is wrong with a safetensors header that the crate refuses as a whole ("invalid
//! offset for tensor", "not fully covered"): the tensor it is wrong about, and how.

use safetensors::tensor::TensorInfo;

/// The first problem of the header of `bytes` that names a tensor, looked for in the order a
/// reader meets them: a tensor of `required` missing, a tensor whose shape and type take
/// other bytes than its offsets hold, a tensor that does not start where the one before it
/// ends. `None` where the header cannot be read or none of these is the problem.
pub fn diagnose(bytes: &[u8], required: &[String]) -> Option<String> {
    let mut tensors = tensor_infos(bytes)?;
    if let Some(name) = required
        .iter()
        .find(|n| !tensors.iter().any(|(t, _)| t == *n))
    {
        return Some(format!("missing tensor {name}"));
    }
    for (name, info) in &tensors {
        let (start, end) = info.data_offsets;
        // In 128 bits: a header's shape may multiply past any file's size.
        let elements = (info.shape.iter()).fold(1u128, |n, &d| n.saturating_mul(d as u128));
        let taken = elements.saturating_mul(info.dtype.bitsize() as u128) / 8;
        if end < start || (end - start) as u128 != taken {
            return Some(format!(
                "tensor {name}: its shape {:?} of {:?} takes {taken} bytes, and its data_offsets \
                 [{start}, {end}] give it {}",
                info.shape,
                info.dtype,
                end as i128 - start as i128
            ));
        }
    }
    tensors.sort_by_key(|(_, info)| info.data_offsets);
    let mut end_before = (0, None);
    for (name, info) in &tensors {
        let start = info.data_offsets.0;
        if start != end_before.0 {
            let after = end_before
                .1
                .map_or("the data's start".into(), |n| format!("{n}'s end"));
            return Some(format!(
                "tensor {name} starts at byte {start} of the data, where {after} is at byte {}: \
                 tensors must follow one another without gaps or overlaps",
                end_before.0
            ));
        }
        end_before = (info.data_offsets.1, Some(name));
    }
    None
}

/// The header's tensors, by name, where it parses as JSON (`__metadata__` left out).
fn tensor_infos(bytes: &[u8]) -> Option<Vec<(String, TensorInfo)>> {
    let length = u64::from_le_bytes(bytes.get(..8)?.try_into().ok()?);
    let end = 8usize.checked_add(usize::try_from(length).ok()?)?;
    let header: serde_json::Map<String, serde_json::Value> =
        serde_json::from_slice(bytes.get(8..end)?).ok()?;
    header
        .into_iter()
        .filter(|(name, _)| name != "__metadata__")
        .map(|(name, value)| Some((name, serde_json::from_value(value).ok()?)))
        .collect()
}
