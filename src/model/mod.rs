//! The NeMF prior in candle: networks, losses, training, weights on disk.

pub mod adam;
pub mod checkpoint;
pub mod data;
pub mod fastdec;
pub mod fastgmp;
pub mod fit;
pub mod fk;
pub mod gmp;
pub mod init;
pub mod kernels;
pub mod keyenc;
pub mod latent_prior;
pub mod loss;
pub mod nemf;
pub mod ops;
pub mod prior;
pub mod skelconv;
pub mod train;
pub mod weights_in;
