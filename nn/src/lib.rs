//! The neural-network layers armarl needs, each a small struct with an explicit `forward`
//! and `backward`, generic over f32 (training) and f64 (gradient checks), with the matrix
//! products done by `matrixmultiply`. An explicit backward is what the paper's training
//! split needs: the BS hands each agent `∂L/∂Q_k` and `∂L/∂χ_k`, and the agent runs its
//! own backward from there.
//!
//! Modules:
//! - [`real`]: the scalar types and the strided matrix product.
//! - [`param`]: parameters, the module visitor, Adam, gradient clipping.
//! - [`linear`]: the linear layer and ReLU.
//! - [`gru`]: the GRU cell (PyTorch's equations).
//! - [`layer_norm`]: layer normalisation.
//! - [`attention`]: multi-head self-attention under a band mask over slots.
//! - [`checkpoint`]: safetensors checkpoints of parameters and optimizer states.
//! - [`gradcheck`]: central finite differences for gradient tests.

// Numeric kernels index several parallel arrays with one counter; iterator chains would hide
// the formula.
#![allow(clippy::needless_range_loop)]

pub mod attention;
pub mod checkpoint;
pub mod gradcheck;
pub mod gru;
pub mod layer_norm;
pub mod linear;
pub mod param;
pub mod real;

pub use param::{Adam, Module, Param};
pub use real::Real;
