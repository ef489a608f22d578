//! What is wrong with a safetensors header that the crate refuses as a whole ("invalid
//! offset for tensor", "not fully covered"): the tensor it is wrong about, and how.

use safetensors::tensor::TensorInfo;

/// The first problem of the header of `bytes` that names a tensor, looked for in the order a
/// reader meets them: a header that is JSON but no object of tensors, an entry that is no
/// tensor's, a tensor of `required` missing, a tensor whose shape and type take other bytes
/// than its offsets hold, a tensor that does not start where the one before it ends. `None`
/// where the header is not JSON or none of these is the problem.
pub fn diagnose(bytes: &[u8], required: &[String]) -> Option<String> {
    let mut tensors = match tensor_infos(bytes)? {
        Ok(tensors) => tensors,
        Err(said) => return Some(said),
    };
    if let Some(name) = required
        .iter()
        .find(|n| !tensors.iter().any(|(t, _)| t == *n))
    {
        return Some(format!("missing tensor {name}"));
    }
    for (name, info) in &tensors {
        let (start, end) = info.data_offsets;
        // In 128 bits, checked: a header's shape may multiply past any file's size.
        let bits = (info.shape.iter()).try_fold(info.dtype.bitsize() as u128, |n, &d| {
            n.checked_mul(d as u128)
        });
        let taken = bits.map(|bits| bits / 8);
        if end < start || taken != Some((end - start) as u128) {
            let taken = taken.map_or("more bytes than any file holds".into(), |n| {
                format!("{n} bytes")
            });
            return Some(format!(
                "tensor {name}: its shape {:?} of {:?} takes {taken}, and its data_offsets \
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

/// The header's tensors, by name (`__metadata__` left out), where it is JSON: an error naming
/// what is not a tensor's entry, or a header that is not an object of them.
fn tensor_infos(bytes: &[u8]) -> Option<Result<Vec<(String, TensorInfo)>, String>> {
    let length = u64::from_le_bytes(bytes.get(..8)?.try_into().ok()?);
    let end = 8usize.checked_add(usize::try_from(length).ok()?)?;
    let header: serde_json::Value = serde_json::from_slice(bytes.get(8..end)?).ok()?;
    let serde_json::Value::Object(header) = header else {
        return Some(Err(
            "its header is JSON but not an object of tensors by name".into(),
        ));
    };
    let entries = header
        .into_iter()
        .filter(|(name, _)| name != "__metadata__");
    Some(
        entries
            .map(|(name, value)| match serde_json::from_value(value) {
                Ok(info) => Ok((name, info)),
                Err(error) => Err(format!(
                    "tensor {name}: its header entry is not a tensor's dtype, shape and \
                     data_offsets ({error})"
                )),
            })
            .collect(),
    )
}
