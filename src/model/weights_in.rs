//! Networks for inference built straight from their weights file.
//!
//! Training builds a network over a `VarMap` (random initial values) and
//! copies a file into it (`checkpoint::load_into`); doing the same to run a
//! shipped model drew ~11 M random numbers and held every weight twice
//! before the first edit, most of a CLI command's start-up. Here each
//! variable the network asks for is read from the file as it is built,
//! checked as `load_into` checks it (`checkpoint::checked_f32`: present,
//! the shape the network expects, finite) and converted to f32 once.

use std::collections::HashMap;
use std::path::Path;
use std::sync::{Arc, Mutex};

use candle_core::{DType, Device, Shape, Tensor};
use candle_nn::VarBuilder;
use candle_nn::var_builder::SimpleBackend;

use super::checkpoint::{self, WeightsError};

/// Builds `f`'s network from the tensors of `weights`; `json` names the
/// description in errors that are not about one tensor.
pub fn build<T>(weights: &Path, json: &Path, f: impl FnOnce(VarBuilder<'static>) -> candle_core::Result<T>) -> Result<T, WeightsError> {
    build_from(checkpoint::read_tensors(weights)?, &weights.display().to_string(), json, f)
}

/// [`build`] from tensors already read; `path` names their file in errors.
fn build_from<T>(
    tensors: HashMap<String, Tensor>,
    path: &str,
    json: &Path,
    f: impl FnOnce(VarBuilder<'static>) -> candle_core::Result<T>,
) -> Result<T, WeightsError> {
    let fault = Arc::new(Mutex::new(None));
    let backend = Checked { tensors, path: path.to_string(), fault: fault.clone() };
    let vb = VarBuilder::from_backend(Box::new(backend), DType::F32, Device::Cpu);
    f(vb).map_err(|e| {
        let mut fault = fault.lock().unwrap_or_else(|p| p.into_inner());
        fault.take().unwrap_or_else(|| WeightsError::Build { path: json.display().to_string(), msg: e.to_string() })
    })
}

/// Hands out the file's tensors, keeping the first fault found so that the
/// caller reports it as a [`WeightsError`] rather than candle's message.
struct Checked {
    tensors: HashMap<String, Tensor>,
    path: String,
    fault: Arc<Mutex<Option<WeightsError>>>,
}

impl Checked {
    fn fail(&self, e: WeightsError) -> candle_core::Error {
        let msg = e.to_string();
        let mut fault = self.fault.lock().unwrap_or_else(|p| p.into_inner());
        fault.get_or_insert(e);
        candle_core::Error::Msg(msg)
    }

    fn take(&self, name: &str, want: Option<&Shape>) -> candle_core::Result<Tensor> {
        checkpoint::checked_f32(&self.tensors, name, want.map(|s| s.dims()), &self.path).map_err(|e| self.fail(e))
    }
}

impl SimpleBackend for Checked {
    fn get(&self, s: Shape, name: &str, _: candle_nn::Init, dtype: DType, dev: &Device) -> candle_core::Result<Tensor> {
        self.take(name, Some(&s))?.to_device(dev)?.to_dtype(dtype)
    }

    fn get_unchecked(&self, name: &str, dtype: DType, dev: &Device) -> candle_core::Result<Tensor> {
        self.take(name, None)?.to_device(dev)?.to_dtype(dtype)
    }

    fn contains_tensor(&self, name: &str) -> bool {
        self.tensors.contains_key(name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn linear(vb: VarBuilder<'static>) -> candle_core::Result<candle_nn::Linear> {
        candle_nn::linear(3, 2, vb.pp("fc"))
    }

    fn tensors(w: Tensor) -> HashMap<String, Tensor> {
        let dev = Device::Cpu;
        HashMap::from([("fc.weight".to_string(), w), ("fc.bias".to_string(), Tensor::zeros(2, DType::F16, &dev).unwrap())])
    }

    #[test]
    fn builds_from_the_file_and_names_what_is_wrong() {
        let dev = Device::Cpu;
        let json = Path::new("m.json");
        let w = Tensor::arange(0f32, 6.0, &dev).unwrap().reshape((2, 3)).unwrap().to_dtype(DType::F16).unwrap();
        let l = build_from(tensors(w), "m.safetensors", json, linear).unwrap();
        assert_eq!(l.weight().dtype(), DType::F32);
        assert_eq!(l.weight().flatten_all().unwrap().to_vec1::<f32>().unwrap(), vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0]);
        let mut gone = tensors(Tensor::zeros((2, 3), DType::F32, &dev).unwrap());
        gone.remove("fc.bias");
        let e = build_from(gone, "m.safetensors", json, linear).err().unwrap();
        assert!(matches!(&e, WeightsError::Missing { path, name } if path == "m.safetensors" && name == "fc.bias"), "{e}");
        let e = build_from(tensors(Tensor::zeros((3, 3), DType::F32, &dev).unwrap()), "m.safetensors", json, linear).err().unwrap();
        assert!(matches!(&e, WeightsError::Shape { name, got, want, .. } if name == "fc.weight" && got == &[3, 3] && want == &[2, 3]), "{e}");
        let nan = Tensor::new(&[[0f32, 1.0, f32::NAN], [0.0, 0.0, 0.0]], &dev).unwrap();
        let e = build_from(tensors(nan), "m.safetensors", json, linear).err().unwrap();
        assert!(matches!(&e, WeightsError::NonFinite { name, .. } if name == "fc.weight"), "{e}");
        // A network that fails for its own reason names the description.
        let e = build_from(HashMap::new(), "m.safetensors", json, |_| -> candle_core::Result<()> { Err(candle_core::Error::Msg("no".into())) }).err().unwrap();
        assert!(matches!(&e, WeightsError::Build { path, .. } if path == "m.json"), "{e}");
    }
}
