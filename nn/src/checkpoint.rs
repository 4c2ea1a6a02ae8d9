//! Checkpoints as safetensors files: every parameter under its layer path, the optimizer's
//! moments under `adam.m.<path>` and `adam.v.<path>`, and plain metadata (the Adam step,
//! what the file holds). numpy and PyTorch users read them with the `safetensors` package.
//!
//! Every file carries a CRC-32 (the `crc32fast` crate) of its contents in its metadata,
//! under [`CHECKSUM_KEY`]: of each tensor's name, dtype, shape and offsets, of every other
//! metadata entry, and of the whole data section. [`Checkpoint::open`] recomputes it and
//! refuses a file whose checksum differs or is missing, so a flipped bit anywhere in a
//! tensor is an error naming the file and both checksums, not a silently different run.

use std::collections::HashMap;
use std::path::Path;

use safetensors::tensor::{Dtype, TensorView};

use crate::param::{Adam, Module, Param};
use crate::real::Real;

#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("checkpoint {path} cannot be read or written")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("checkpoint {path}: not a safetensors file: {message}")]
    Format { path: String, message: String },
    #[error("checkpoint {path}: tensor {name} is missing")]
    Missing { path: String, name: String },
    #[error("checkpoint {path}: tensor {name} is {found}, expected {expected}")]
    Mismatch {
        path: String,
        name: String,
        found: String,
        expected: String,
    },
    #[error(
        "checkpoint {path} is damaged: its contents have CRC-32 {computed}, but the file says {stored}"
    )]
    Checksum {
        path: String,
        stored: String,
        computed: String,
    },
    #[error(
        "checkpoint {path} carries no checksum (metadata `{CHECKSUM_KEY}`): it was not written by this armarl and cannot be checked"
    )]
    Unchecked { path: String },
    #[error("checkpoint {path}: metadata {key} is missing or not valid ({found:?})")]
    Metadata {
        path: String,
        key: String,
        found: Option<String>,
    },
}

fn dtype<T: Real>() -> Dtype {
    if T::DTYPE == "F64" {
        Dtype::F64
    } else {
        Dtype::F32
    }
}

fn to_bytes<T: Real>(v: &[T]) -> Vec<u8> {
    let mut out = Vec::with_capacity(std::mem::size_of_val(v));
    for &x in v {
        if T::DTYPE == "F64" {
            out.extend_from_slice(&x.as_f64().to_le_bytes());
        } else {
            out.extend_from_slice(&(x.as_f64() as f32).to_le_bytes());
        }
    }
    out
}

fn from_bytes<T: Real>(b: &[u8]) -> Vec<T> {
    if T::DTYPE == "F64" {
        b.chunks_exact(8)
            .map(|c| T::of(f64::from_le_bytes(c.try_into().unwrap_or([0; 8]))))
            .collect()
    } else {
        b.chunks_exact(4)
            .map(|c| {
                T::of(f64::from(f32::from_le_bytes(
                    c.try_into().unwrap_or([0; 4]),
                )))
            })
            .collect()
    }
}

/// The metadata key of a file's checksum: the CRC-32 of its contents as 8 hex digits.
pub const CHECKSUM_KEY: &str = "checksum_crc32";

/// The CRC-32 of a parsed file's contents: each tensor's name, dtype, shape and offsets
/// and every metadata entry but the checksum itself, both in name order, then the data
/// section. The header's layout (key order, spaces, padding) does not count; what it says
/// does.
fn contents_checksum(meta: &safetensors::tensor::Metadata, data: &[u8]) -> u32 {
    let mut h = crc32fast::Hasher::new();
    let mut tensors: Vec<_> = meta.tensors().into_iter().collect();
    tensors.sort_by(|a, b| a.0.cmp(&b.0));
    for (name, info) in tensors {
        h.update(
            format!(
                "tensor {name} {:?} {:?} {:?}\n",
                info.dtype, info.shape, info.data_offsets
            )
            .as_bytes(),
        );
    }
    if let Some(m) = meta.metadata() {
        let mut entries: Vec<_> = m.iter().filter(|(k, _)| *k != CHECKSUM_KEY).collect();
        entries.sort();
        for (k, v) in entries {
            // Lengths first: no two different entry lists hash the same text.
            h.update(format!("meta {} {} {k}={v}\n", k.len(), v.len()).as_bytes());
        }
    }
    h.update(data);
    h.finalize()
}

fn hex(crc: u32) -> String {
    format!("{crc:08x}")
}

/// Parses `bytes` as safetensors: the header's length and what it says.
fn parse(
    path: &str,
    bytes: &[u8],
) -> Result<(usize, safetensors::tensor::Metadata), CheckpointError> {
    safetensors::SafeTensors::read_metadata(bytes).map_err(|e| CheckpointError::Format {
        path: path.to_string(),
        message: e.to_string(),
    })
}

/// Checks the checksum of a whole file's `bytes`.
fn verify(path: &str, bytes: &[u8]) -> Result<(), CheckpointError> {
    let (n, meta) = parse(path, bytes)?;
    let stored = meta
        .metadata()
        .as_ref()
        .and_then(|m| m.get(CHECKSUM_KEY))
        .cloned()
        .ok_or_else(|| CheckpointError::Unchecked {
            path: path.to_string(),
        })?;
    // `read_metadata` checked that the header and the data fill the buffer exactly.
    let data = bytes.get(8 + n..).unwrap_or(&[]);
    let computed = hex(contents_checksum(&meta, data));
    if stored != computed {
        return Err(CheckpointError::Checksum {
            path: path.to_string(),
            stored,
            computed,
        });
    }
    Ok(())
}

/// Tensors to write: (name, shape, data).
#[derive(Debug, Default)]
pub struct TensorSet {
    tensors: Vec<(String, Vec<usize>, Vec<u8>, Dtype)>,
    metadata: HashMap<String, String>,
}

impl TensorSet {
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds every parameter of a module under its name.
    pub fn add_module<T: Real, M: Module<T>>(&mut self, module: &M) {
        self.add_module_prefixed(module, "");
    }

    /// Adds every parameter of a module under `prefix` + its name (a target network's
    /// copy, say).
    pub fn add_module_prefixed<T: Real, M: Module<T>>(&mut self, module: &M, prefix: &str) {
        module.visit(&mut |p: &Param<T>| {
            self.tensors.push((
                format!("{prefix}{}", p.name),
                p.shape.clone(),
                to_bytes(&p.value),
                dtype::<T>(),
            ));
        });
    }

    /// Adds a module's Adam moments as `adam.m.<name>`, `adam.v.<name>` and its step.
    pub fn add_adam<T: Real, M: Module<T>>(&mut self, module: &M, adam: &Adam<T>, prefix: &str) {
        let mut i = 0;
        module.visit(&mut |p: &Param<T>| {
            self.tensors.push((
                format!("{prefix}.m.{}", p.name),
                p.shape.clone(),
                to_bytes(&adam.m[i]),
                dtype::<T>(),
            ));
            self.tensors.push((
                format!("{prefix}.v.{}", p.name),
                p.shape.clone(),
                to_bytes(&adam.v[i]),
                dtype::<T>(),
            ));
            i += 1;
        });
        self.metadata
            .insert(format!("{prefix}.step"), adam.step.to_string());
    }

    /// Adds a plain tensor of f32, u32 or u64 (memories, counters, stream positions).
    pub fn add_plain<P: Plain>(&mut self, name: &str, shape: &[usize], data: &[P]) {
        let bytes = data.iter().flat_map(|x| x.le_bytes()).collect();
        self.push_raw(name, shape, bytes, P::DTYPE);
    }

    fn push_raw(&mut self, name: &str, shape: &[usize], bytes: Vec<u8>, dt: Dtype) {
        self.tensors
            .push((name.to_string(), shape.to_vec(), bytes, dt));
    }

    pub fn add_metadata(&mut self, key: &str, value: &str) {
        self.metadata.insert(key.to_string(), value.to_string());
    }

    /// Writes the file, with its checksum, atomically: to a temporary beside it, fsync,
    /// rename.
    pub fn save(&self, path: &Path) -> Result<(), CheckpointError> {
        let views: Vec<(String, TensorView<'_>)> = self
            .tensors
            .iter()
            .map(|(name, shape, data, dt)| {
                TensorView::new(*dt, shape.clone(), data)
                    .map(|v| (name.clone(), v))
                    .map_err(|e| CheckpointError::Format {
                        path: path.display().to_string(),
                        message: e.to_string(),
                    })
            })
            .collect::<Result<_, _>>()?;
        let shown = path.display().to_string();
        let serialize = |metadata: HashMap<String, String>| {
            safetensors::serialize(views.iter().map(|(n, v)| (n, v)), Some(metadata)).map_err(|e| {
                CheckpointError::Format {
                    path: shown.clone(),
                    message: e.to_string(),
                }
            })
        };
        // Serialized once to learn the layout the checksum covers (the metadata does not
        // move the data), then again with the checksum in the metadata.
        let mut metadata = self.metadata.clone();
        metadata.remove(CHECKSUM_KEY);
        let plain = serialize(metadata.clone())?;
        let (n, meta) = parse(&shown, &plain)?;
        let crc = contents_checksum(&meta, plain.get(8 + n..).unwrap_or(&[]));
        metadata.insert(CHECKSUM_KEY.to_string(), hex(crc));
        let bytes = serialize(metadata)?;
        let io = |source| CheckpointError::Io {
            path: path.display().to_string(),
            source,
        };
        if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).map_err(io)?;
        }
        write_atomic(path, &bytes).map_err(io)
    }
}

/// Replaces `path` with `bytes` so that a reader (or a restart after a crash) sees either
/// the old file or the whole new one: the bytes go to `<path>.tmp` beside it, are fsynced,
/// renamed over `path`, and the folder is fsynced so the rename itself is on disk.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    use std::io::Write;
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = std::path::PathBuf::from(tmp);
    {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
    }
    std::fs::rename(&tmp, path)?;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    std::fs::File::open(dir)?.sync_all()
}

/// A scalar type stored as a plain (non-parameter) tensor, little-endian.
pub trait Plain: Copy {
    const DTYPE: Dtype;
    const SIZE: usize;
    fn le_bytes(self) -> impl Iterator<Item = u8>;
    /// From exactly `SIZE` bytes.
    fn from_le(bytes: &[u8]) -> Self;
}

macro_rules! plain {
    ($t:ty, $dtype:expr) => {
        impl Plain for $t {
            const DTYPE: Dtype = $dtype;
            const SIZE: usize = std::mem::size_of::<$t>();
            fn le_bytes(self) -> impl Iterator<Item = u8> {
                self.to_le_bytes().into_iter()
            }
            fn from_le(bytes: &[u8]) -> Self {
                let mut a = [0u8; std::mem::size_of::<$t>()];
                a.copy_from_slice(bytes);
                <$t>::from_le_bytes(a)
            }
        }
    };
}
plain!(f32, Dtype::F32);
plain!(u32, Dtype::U32);
plain!(u64, Dtype::U64);

/// The folder of a run's checkpoints of one epoch: `<checkpoints>/epoch-NNNN`.
pub fn epoch_dir(checkpoints: &Path, epoch: u64) -> std::path::PathBuf {
    checkpoints.join(format!("epoch-{epoch:04}"))
}

/// A checkpoint file read into memory.
pub struct Checkpoint {
    path: String,
    bytes: Vec<u8>,
}

impl Checkpoint {
    /// Reads a checkpoint file and checks it: a file that is not safetensors, or whose
    /// checksum is missing or differs from its contents', is refused naming the file.
    pub fn open(path: &Path) -> Result<Self, CheckpointError> {
        let bytes = std::fs::read(path).map_err(|source| CheckpointError::Io {
            path: path.display().to_string(),
            source,
        })?;
        let c = Self {
            path: path.display().to_string(),
            bytes,
        };
        c.tensors()?;
        verify(&c.path, &c.bytes)?;
        Ok(c)
    }

    fn tensors(&self) -> Result<safetensors::SafeTensors<'_>, CheckpointError> {
        safetensors::SafeTensors::deserialize(&self.bytes).map_err(|e| CheckpointError::Format {
            path: self.path.clone(),
            message: e.to_string(),
        })
    }

    /// A metadata value that must be a non-negative integer.
    pub fn metadata_number(&self, key: &str) -> Result<u64, CheckpointError> {
        self.metadata_parsed(key)
    }

    pub fn metadata(&self, key: &str) -> Option<String> {
        let (_, meta) = safetensors::SafeTensors::read_metadata(&self.bytes).ok()?;
        meta.metadata().as_ref()?.get(key).cloned()
    }

    fn read<T: Real>(&self, name: &str, shape: &[usize]) -> Result<Vec<T>, CheckpointError> {
        let st = self.tensors()?;
        let view = st.tensor(name).map_err(|_| CheckpointError::Missing {
            path: self.path.clone(),
            name: name.to_string(),
        })?;
        if view.shape() != shape || view.dtype() != dtype::<T>() {
            return Err(CheckpointError::Mismatch {
                path: self.path.clone(),
                name: name.to_string(),
                found: format!("{:?} {:?}", view.dtype(), view.shape()),
                expected: format!("{} {:?}", T::DTYPE, shape),
            });
        }
        Ok(from_bytes(view.data()))
    }

    /// A plain tensor of `dtype` whose shape `check` accepts: its shape and raw bytes.
    fn raw(
        &self,
        name: &str,
        dt: Dtype,
        check: &dyn Fn(&[usize]) -> bool,
    ) -> Result<(Vec<usize>, Vec<u8>), CheckpointError> {
        let st = self.tensors()?;
        let view = st.tensor(name).map_err(|_| CheckpointError::Missing {
            path: self.path.clone(),
            name: name.to_string(),
        })?;
        if view.dtype() != dt || !check(view.shape()) {
            return Err(CheckpointError::Mismatch {
                path: self.path.clone(),
                name: name.to_string(),
                found: format!("{:?} {:?}", view.dtype(), view.shape()),
                expected: format!("{dt:?} of another shape"),
            });
        }
        Ok((view.shape().to_vec(), view.data().to_vec()))
    }

    /// A plain tensor of f32, u32 or u64 whose shape `check` accepts.
    pub fn read_plain<P: Plain>(
        &self,
        name: &str,
        check: &dyn Fn(&[usize]) -> bool,
    ) -> Result<(Vec<usize>, Vec<P>), CheckpointError> {
        let (shape, b) = self.raw(name, P::DTYPE, check)?;
        Ok((shape, b.chunks_exact(P::SIZE).map(P::from_le).collect()))
    }

    /// The path the checkpoint was read from.
    pub fn path(&self) -> &str {
        &self.path
    }

    /// A metadata value that must parse as `T`, named in the error otherwise.
    pub fn metadata_parsed<T: std::str::FromStr>(&self, key: &str) -> Result<T, CheckpointError> {
        let found = self.metadata(key);
        found
            .as_deref()
            .and_then(|s| s.parse().ok())
            .ok_or_else(|| CheckpointError::Metadata {
                path: self.path.clone(),
                key: key.to_string(),
                found: found.clone(),
            })
    }

    /// Loads every parameter of `module` by name; on any error the module is unchanged.
    pub fn load_module<T: Real, M: Module<T>>(
        &self,
        module: &mut M,
    ) -> Result<(), CheckpointError> {
        self.load_module_prefixed(module, "")
    }

    /// Loads every parameter of `module` from `prefix` + its name.
    pub fn load_module_prefixed<T: Real, M: Module<T>>(
        &self,
        module: &mut M,
        prefix: &str,
    ) -> Result<(), CheckpointError> {
        let mut values = Vec::new();
        let mut err = None;
        module.visit(
            &mut |p| match self.read::<T>(&format!("{prefix}{}", p.name), &p.shape) {
                Ok(v) => values.push(v),
                Err(e) => {
                    err.get_or_insert(e);
                }
            },
        );
        if let Some(e) = err {
            return Err(e);
        }
        let mut i = 0;
        module.visit_mut(&mut |p| {
            p.value.copy_from_slice(&values[i]);
            i += 1;
        });
        Ok(())
    }

    /// Loads Adam moments and step saved by [`TensorSet::add_adam`] with the same prefix.
    pub fn load_adam<T: Real, M: Module<T>>(
        &self,
        module: &M,
        adam: &mut Adam<T>,
        prefix: &str,
    ) -> Result<(), CheckpointError> {
        let step = self.metadata_number(&format!("{prefix}.step"))?;
        let mut m = Vec::new();
        let mut v = Vec::new();
        let mut err = None;
        module.visit(&mut |p| {
            let r = self
                .read::<T>(&format!("{prefix}.m.{}", p.name), &p.shape)
                .and_then(|a| {
                    Ok((
                        a,
                        self.read::<T>(&format!("{prefix}.v.{}", p.name), &p.shape)?,
                    ))
                });
            match r {
                Ok((a, b)) => {
                    m.push(a);
                    v.push(b);
                }
                Err(e) => {
                    err.get_or_insert(e);
                }
            }
        });
        if let Some(e) = err {
            return Err(e);
        }
        adam.m = m;
        adam.v = v;
        adam.step = step;
        Ok(())
    }
}
