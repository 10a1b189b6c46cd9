//! The learner's state file (`state/learner.bin` of a run): networks with their Adam
//! moments, so that a resumed run goes on exactly where it stopped. Policies for playing
//! are ONNX files (`onnx`); this file is only for resuming.
//!
//! Layout, little-endian: the magic `POMMNET1`, a `u32` count of networks, then per
//! network its weights, its Adam step count (`u64`) and its first and second moments,
//! each set of weights written as a `u32` layer count and per layer `u32 d_in`,
//! `u32 d_out`, `d_in·d_out` weights and `d_out` biases (`f32`).

use crate::model::{Dense, DenseMlp};
use crate::nn::Adam;
use anyhow::{bail, Context};

const MAGIC: &[u8; 8] = b"POMMNET1";
/// Widths above this are refused as corrupt before anything is allocated.
const MAX_WIDTH: u32 = 1 << 16;

/// The bytes of `nets`.
pub fn encode(nets: &[(&DenseMlp, &Adam)]) -> Vec<u8> {
    let mut out = MAGIC.to_vec();
    out.extend((nets.len() as u32).to_le_bytes());
    for (net, adam) in nets {
        write_net(&mut out, net);
        out.extend(adam.steps.to_le_bytes());
        write_net(&mut out, &adam.m);
        write_net(&mut out, &adam.v);
    }
    out
}

/// The networks of `bytes`, or what is wrong with them.
pub fn decode(bytes: &[u8]) -> anyhow::Result<Vec<(DenseMlp, Adam)>> {
    let mut r = Reader { bytes, at: 0 };
    if r.take(8).ok() != Some(MAGIC.as_slice()) {
        bail!("not a learner state file (no POMMNET1 magic)");
    }
    let count = r.u32()?;
    let mut nets = Vec::new();
    for k in 0..count {
        let read = |r: &mut Reader| -> anyhow::Result<(DenseMlp, Adam)> {
            let net = r.net()?;
            let steps = u64::from_le_bytes(r.take(8)?.try_into().expect("8 bytes"));
            let (m, v) = (r.net()?, r.net()?);
            if m.widths() != net.widths() || v.widths() != net.widths() {
                bail!("its Adam moments do not have the network's widths");
            }
            Ok((net, Adam { m, v, steps }))
        };
        nets.push(read(&mut r).with_context(|| format!("network {k}"))?);
    }
    if r.at != bytes.len() {
        bail!("{} bytes after the last network", bytes.len() - r.at);
    }
    Ok(nets)
}

fn write_net(out: &mut Vec<u8>, net: &DenseMlp) {
    out.extend((net.layers.len() as u32).to_le_bytes());
    for l in &net.layers {
        out.extend((l.d_in as u32).to_le_bytes());
        out.extend((l.d_out as u32).to_le_bytes());
        for v in l.weight.iter().chain(&l.bias) {
            out.extend(v.to_le_bytes());
        }
    }
}

struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take(&mut self, n: usize) -> anyhow::Result<&[u8]> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.bytes.len());
        let Some(end) = end else {
            bail!("the file ends early, at byte {}", self.bytes.len());
        };
        let s = &self.bytes[self.at..end];
        self.at = end;
        Ok(s)
    }

    fn u32(&mut self) -> anyhow::Result<u32> {
        Ok(u32::from_le_bytes(
            self.take(4)?.try_into().expect("4 bytes"),
        ))
    }

    fn floats(&mut self, n: usize) -> anyhow::Result<Vec<f32>> {
        let raw = self.take(n.checked_mul(4).context("a layer too large")?)?;
        Ok(raw
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
            .collect())
    }

    fn net(&mut self) -> anyhow::Result<DenseMlp> {
        let layers = self.u32()?;
        if layers == 0 || layers > 64 {
            bail!("{layers} layers");
        }
        let mut net = DenseMlp { layers: Vec::new() };
        for i in 0..layers {
            let (d_in, d_out) = (self.u32()?, self.u32()?);
            if d_in == 0 || d_out == 0 || d_in > MAX_WIDTH || d_out > MAX_WIDTH {
                bail!("layer {i} is {d_in}×{d_out}");
            }
            let (d_in, d_out) = (d_in as usize, d_out as usize);
            net.layers.push(Dense {
                d_in,
                d_out,
                weight: self.floats(d_in * d_out)?,
                bias: self.floats(d_out)?,
            });
        }
        net.validate().map_err(anyhow::Error::msg)?;
        Ok(net)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn networks_round_trip_and_damaged_files_are_named() {
        let net = crate::model::tests::random_net(&[5, 3, 2], 4);
        let mut adam = Adam::new(&net);
        adam.steps = 12;
        adam.v.layers[1].weight[0] = 0.5;
        let bytes = encode(&[(&net, &adam), (&net, &adam)]);
        let back = decode(&bytes).unwrap();
        assert_eq!(back, vec![(net.clone(), adam.clone()); 2]);
        let err = format!("{:#}", decode(&bytes[..bytes.len() - 3]).unwrap_err());
        assert!(
            err.contains("network 1") && err.contains("ends early"),
            "{err}"
        );
        assert!(format!("{:#}", decode(b"PK\x03\x04").unwrap_err()).contains("magic"));
        let mut extra = bytes.clone();
        extra.push(0);
        assert!(format!("{:#}", decode(&extra).unwrap_err()).contains("after the last"));
    }
}
