//! Residual weights as files: safetensors with PyTorch's `nn.Sequential` names.
//!
//! A file holds the MLP of section IV-A as a torch state dict would:
//! `0.weight` `[H1, I]`, `0.bias` `[H1]`, `2.weight` `[H2, H1]`, `2.bias`, ...,
//! `{2L}.weight` `[O, HL]` (the linear layers sit at even indices, the `Tanh`
//! modules between them), in F32 or F64. Three optional tensors carry the
//! scaling the network was trained with: `input_mean` and `input_std` (`[I]`,
//! the network sees `(h - mean) / std`) and `output_scale` (`[O]`, the residual
//! is `output_scale * net(..)`). They are folded into the first and last layers
//! on load ([`WeightsFile::folded`]), so the generated kernels never see them.
//!
//! The header's `__metadata__` says what the network was trained for, and a
//! load checks it against the model ([`WeightsFile::check`]):
//!
//! | key | example | meaning |
//! |---|---|---|
//! | `features` | `["u","v","r","f1","f2","f3","f4"]` | per-sample features, JSON list |
//! | `history` | `22` | past samples besides the newest |
//! | `dt` | `0.1` | sampling period, s |
//! | `outputs` | `["surge","sway","yaw"]` | acceleration rows, JSON list |
//! | `activation` | `tanh` | optional; `tanh` is the one supported |
//! | `format` | `asv-residual-v1` | optional; other values are rejected |
//! | `window` | `held` | optional; `held` (the default) or `rolling`, see [`WindowMode`] and [`WeightsFile::window`] |
//!
//! Any other metadata (training seeds, the window mode, ...) is kept in
//! [`WeightsFile::extra`] and written back unchanged.

use std::collections::BTreeMap;
use std::path::Path;

/// The `format` value this module writes and accepts.
pub const FORMAT: &str = "asv-residual-v1";

/// What a residual network is for: the model's window and outputs.
#[derive(Clone, Debug, PartialEq)]
pub struct ResidualLayout {
    /// Per-sample feature names, in input order (`u`, `v`, `r`, `f1`, ...).
    pub features: Vec<String>,
    /// Past samples besides the newest one.
    pub history: usize,
    /// Sampling period, s.
    pub dt: f64,
    /// Hidden layer widths.
    pub hidden: Vec<usize>,
    /// Output axes (`surge`, `sway`, `yaw`), in output order.
    pub outputs: Vec<String>,
    /// The newest sample's features the network sees (`[residual] newest`), in
    /// `features`' order: in a model's layout, the first-layer columns of the
    /// newest sample's other features must be zero ([`WeightsFile::check`]). A
    /// file's own layout lists all its features.
    pub newest: Vec<String>,
}

impl ResidualLayout {
    /// Network inputs: features times (newest sample + history).
    pub fn inputs(&self) -> usize {
        self.features.len() * (self.history + 1)
    }

    /// Layer sizes from the input to the output.
    pub fn sizes(&self) -> Vec<usize> {
        let mut s = vec![self.inputs()];
        s.extend(&self.hidden);
        s.push(self.outputs.len());
        s
    }

    /// Length of the flat weight vector of the generated crates (each layer's
    /// weight rows, then its biases).
    pub fn flat_len(&self) -> usize {
        self.sizes().windows(2).map(|w| w[1] * (w[0] + 1)).sum()
    }
}

/// One dense layer, `y = w x + b` with `w` row-major `[out][in]` (nn.Linear's layout).
#[derive(Clone, Debug, PartialEq)]
pub struct Layer {
    /// Inputs.
    pub n_in: usize,
    /// Outputs.
    pub n_out: usize,
    /// Weights, `n_out * n_in`, row-major.
    pub w: Vec<f64>,
    /// Biases, `n_out`.
    pub b: Vec<f64>,
}

/// The input and output scaling a network was trained with.
#[derive(Clone, Debug, PartialEq)]
pub struct Normalization {
    /// Subtracted from each input.
    pub input_mean: Vec<f64>,
    /// Each centred input is divided by it (all > 0).
    pub input_std: Vec<f64>,
    /// Each network output is multiplied by it.
    pub output_scale: Vec<f64>,
}

/// Storage precision of the tensors in a file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Precision {
    /// 32-bit floats (PyTorch's default).
    F32,
    /// 64-bit floats (what the controller computes in).
    F64,
}

/// The metadata key of the window mode.
pub const WINDOW_KEY: &str = "window";

/// How the residual's window is built inside the horizon, as the network was
/// trained: the `window` metadata (`held` or `rolling`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum WindowMode {
    /// The measured window at every stage (the default, and what a file
    /// without `window` metadata means).
    #[default]
    Held,
    /// The plan's samples roll into the window stage by stage.
    Rolling,
}

impl WindowMode {
    /// Every mode, in the order of their metadata values.
    pub const ALL: [WindowMode; 2] = [WindowMode::Held, WindowMode::Rolling];

    /// The metadata value.
    pub fn name(self) -> &'static str {
        match self {
            WindowMode::Held => "held",
            WindowMode::Rolling => "rolling",
        }
    }

    /// Whether the plan rolls into the window ([`crate::Rti::set_rolling_window`]).
    pub fn is_rolling(self) -> bool {
        self == WindowMode::Rolling
    }
}

impl std::fmt::Display for WindowMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A `window` value that names no [`WindowMode`].
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("`{0}` is not a window mode; `held` or `rolling` expected")]
pub struct UnknownWindowMode(pub String);

impl std::str::FromStr for WindowMode {
    type Err = UnknownWindowMode;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        WindowMode::ALL.into_iter().find(|m| m.name() == s).ok_or_else(|| UnknownWindowMode(s.to_string()))
    }
}

/// A residual network as stored in a file.
#[derive(Clone, Debug, PartialEq)]
pub struct WeightsFile {
    /// What it was trained for.
    pub layout: ResidualLayout,
    /// The dense layers, first to last.
    pub layers: Vec<Layer>,
    /// The scaling, if stored separately from the layers.
    pub normalization: Option<Normalization>,
    /// Further metadata, kept as written.
    pub extra: BTreeMap<String, String>,
}

/// Why a weights file cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum WeightsError {
    /// The file could not be read or written.
    #[error("{file}: {message}")]
    Io {
        /// The file.
        file: String,
        /// The OS error.
        message: String,
    },
    /// Not a readable safetensors file (truncated, bad header, overlapping data).
    #[error("{file}: not a valid safetensors file: {message}")]
    Format {
        /// The file.
        file: String,
        /// The parser's message.
        message: String,
    },
    /// A tensor or metadata entry is missing, has the wrong shape or type, or is not finite.
    #[error("{file}: {message}")]
    Content {
        /// The file.
        file: String,
        /// What is wrong.
        message: String,
    },
    /// Weights were given to a model without a `[residual]`.
    #[error("{file}: the model has no residual network (its spec has no [residual] section)")]
    NoResidual {
        /// The file.
        file: String,
    },
    /// The `window` metadata names no [`WindowMode`].
    #[error("{file}: metadata `window` is `{found}`; `held` or `rolling` expected")]
    UnknownWindow {
        /// The file.
        file: String,
        /// The value found.
        found: String,
    },
    /// The model refused the network's flat weights (a size its layout check
    /// let through: a bug, as the layout fixes the count).
    #[error("{file}: {source}")]
    Refused {
        /// The file.
        file: String,
        /// The model's refusal.
        source: crate::InputError,
    },
    /// The network sees a feature of the newest sample that the model's structure
    /// masks (`[residual] newest` leaves it out): its first-layer column is not zero.
    #[error(
        "{file}: the first layer's column of the newest sample's `{feature}` is not zero (largest |weight| {magnitude:e}), \
         but the model's [residual] newest leaves `{feature}` out: these weights do not fit the structure \
         (train them with `{feature}` masked, or list it in newest)"
    )]
    MaskedColumn {
        /// The file.
        file: String,
        /// The masked feature whose column is not zero (the first such, in feature order).
        feature: String,
        /// The largest magnitude in that column.
        magnitude: f64,
    },
    /// The network was trained for another window, period or output set than the model's.
    #[error("{file}: trained for {what} {found}, but the model has {expected}")]
    Mismatch {
        /// The file.
        file: String,
        /// Which property.
        what: &'static str,
        /// The file's value.
        found: String,
        /// The model's value.
        expected: String,
    },
}

fn content(file: &str, message: impl Into<String>) -> WeightsError {
    WeightsError::Content { file: file.to_string(), message: message.into() }
}

fn json_list(file: &str, key: &str, text: &str) -> Result<Vec<String>, WeightsError> {
    serde_json::from_str::<Vec<String>>(text)
        .map_err(|e| content(file, format!("metadata `{key}` must be a JSON list of names, like [\"u\",\"v\"]: {e}")))
}

/// A tensor read from a file: its shape and its values, row-major.
type Tensor = (Vec<usize>, Vec<f64>);

fn tensor_values(st: &safetensors::SafeTensors<'_>, file: &str, name: &str) -> Result<Option<Tensor>, WeightsError> {
    let view = match st.tensor(name) {
        Ok(v) => v,
        Err(_) => return Ok(None),
    };
    let data = view.data();
    let values: Vec<f64> = match view.dtype() {
        safetensors::Dtype::F32 => {
            data.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f64).collect()
        }
        safetensors::Dtype::F64 => {
            data.chunks_exact(8).map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]])).collect()
        }
        other => return Err(content(file, format!("tensor `{name}` is {other:?}; F32 or F64 expected"))),
    };
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(content(file, format!("tensor `{name}` has a non-finite value at flat index {i}")));
    }
    Ok(Some((view.shape().to_vec(), values)))
}

fn shape_text(s: &[usize]) -> String {
    format!("[{}]", s.iter().map(|d| d.to_string()).collect::<Vec<_>>().join(", "))
}

impl WeightsFile {
    /// A network of `layout`'s sizes with every weight zero.
    pub fn zeros(layout: ResidualLayout) -> Self {
        let layers = layout
            .sizes()
            .windows(2)
            .map(|w| Layer { n_in: w[0], n_out: w[1], w: vec![0.0; w[0] * w[1]], b: vec![0.0; w[1]] })
            .collect();
        Self { layout, layers, normalization: None, extra: BTreeMap::new() }
    }

    /// Parses a file's bytes; `file` names it in errors.
    pub fn from_bytes(bytes: &[u8], file: &str) -> Result<Self, WeightsError> {
        let st = safetensors::SafeTensors::deserialize(bytes)
            .map_err(|e| WeightsError::Format { file: file.to_string(), message: e.to_string() })?;
        let (_, header) = safetensors::SafeTensors::read_metadata(bytes)
            .map_err(|e| WeightsError::Format { file: file.to_string(), message: e.to_string() })?;
        let mut meta: BTreeMap<String, String> =
            header.metadata().clone().map(|m| m.into_iter().collect()).unwrap_or_default();
        let mut take = |key: &str| -> Result<String, WeightsError> {
            meta.remove(key).ok_or_else(|| {
                content(file, format!("metadata `{key}` is missing (needs features, history, dt and outputs)"))
            })
        };
        let features = json_list(file, "features", &take("features")?)?;
        let history_text = take("history")?;
        let history: usize = history_text.trim().parse().map_err(|_| {
            content(file, format!("metadata `history` must be a whole number of samples, found `{history_text}`"))
        })?;
        let dt_text = take("dt")?;
        let dt: f64 = dt_text.trim().parse().ok().filter(|d: &f64| d.is_finite() && *d > 0.0).ok_or_else(|| {
            content(file, format!("metadata `dt` must be a positive number of seconds, found `{dt_text}`"))
        })?;
        let outputs = json_list(file, "outputs", &take("outputs")?)?;
        if let Some(a) = meta.remove("activation") {
            if a != "tanh" {
                return Err(content(
                    file,
                    format!("activation `{a}` is not supported; the generated kernels use tanh"),
                ));
            }
        }
        if let Some(f) = meta.remove("format") {
            if f != FORMAT {
                return Err(content(file, format!("format `{f}` is not `{FORMAT}`")));
            }
        }
        meta.remove("hidden"); // derived from the shapes below
        if features.is_empty() || outputs.is_empty() {
            return Err(content(file, "metadata `features` and `outputs` must not be empty"));
        }

        // The linear layers: 0, 2, 4, ... until the index is missing.
        let mut layers = Vec::new();
        let ni = history.checked_add(1).and_then(|h| h.checked_mul(features.len())).ok_or_else(|| {
            content(file, format!("metadata `history` ({history}) is too large for a network's input"))
        })?;
        let mut n_in = ni;
        loop {
            let idx = 2 * layers.len();
            let wname = format!("{idx}.weight");
            let Some((wshape, w)) = tensor_values(&st, file, &wname)? else { break };
            let bname = format!("{idx}.bias");
            let (bshape, b) = tensor_values(&st, file, &bname)?
                .ok_or_else(|| content(file, format!("tensor `{bname}` is missing (`{wname}` is present)")))?;
            if wshape.len() != 2 || wshape[1] != n_in {
                return Err(content(
                    file,
                    format!("tensor `{wname}` has shape {}; [out, {n_in}] expected", shape_text(&wshape)),
                ));
            }
            // A layer without outputs would free every later size from the data: a
            // tiny file could then claim an input of any size (and its scaling be
            // allocated at that size).
            if wshape[0] == 0 {
                return Err(content(
                    file,
                    format!("tensor `{wname}` has shape {}; a layer needs at least one output", shape_text(&wshape)),
                ));
            }
            if bshape != [wshape[0]] {
                return Err(content(
                    file,
                    format!("tensor `{bname}` has shape {}; [{}] expected", shape_text(&bshape), wshape[0]),
                ));
            }
            layers.push(Layer { n_in, n_out: wshape[0], w, b });
            n_in = wshape[0];
        }
        if layers.is_empty() {
            return Err(content(
                file,
                "tensor `0.weight` is missing: no layers (PyTorch nn.Sequential names expected)",
            ));
        }
        if n_in != outputs.len() {
            return Err(content(
                file,
                format!("the last layer has {n_in} outputs, but metadata `outputs` names {}", outputs.len()),
            ));
        }
        let mean = tensor_values(&st, file, "input_mean")?;
        let std = tensor_values(&st, file, "input_std")?;
        let scale = tensor_values(&st, file, "output_scale")?;
        let normalization = if mean.is_none() && std.is_none() && scale.is_none() {
            None
        } else {
            let vector = |t: Option<(Vec<usize>, Vec<f64>)>, name: &str, n: usize, fill: f64| match t {
                None => Ok(vec![fill; n]),
                Some((s, v)) if s == [n] => Ok(v),
                Some((s, _)) => {
                    Err(content(file, format!("tensor `{name}` has shape {}; [{n}] expected", shape_text(&s))))
                }
            };
            let input_std = vector(std, "input_std", ni, 1.0)?;
            if let Some(i) = input_std.iter().position(|s| *s <= 0.0) {
                return Err(content(file, format!("input_std[{i}] = {} must be positive", input_std[i])));
            }
            Some(Normalization {
                input_mean: vector(mean, "input_mean", ni, 0.0)?,
                input_std,
                output_scale: vector(scale, "output_scale", outputs.len(), 1.0)?,
            })
        };
        let hidden = layers[..layers.len() - 1].iter().map(|l| l.n_out).collect();
        Ok(Self {
            layout: ResidualLayout { newest: features.clone(), features, history, dt, hidden, outputs },
            layers,
            normalization,
            extra: meta,
        })
    }

    /// Reads a file.
    pub fn load(path: &Path) -> Result<Self, WeightsError> {
        let file = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|e| WeightsError::Io { file: file.clone(), message: e.to_string() })?;
        Self::from_bytes(&bytes, &file)
    }

    /// The file's bytes: tensors in `precision`, the layout and [`WeightsFile::extra`] as metadata.
    pub fn to_bytes(&self, precision: Precision) -> Vec<u8> {
        let encode = |v: &[f64]| -> Vec<u8> {
            match precision {
                Precision::F32 => v.iter().flat_map(|x| (*x as f32).to_le_bytes()).collect(),
                Precision::F64 => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            }
        };
        let mut buffers: Vec<(String, Vec<usize>, Vec<u8>)> = Vec::new();
        for (i, l) in self.layers.iter().enumerate() {
            buffers.push((format!("{}.weight", 2 * i), vec![l.n_out, l.n_in], encode(&l.w)));
            buffers.push((format!("{}.bias", 2 * i), vec![l.n_out], encode(&l.b)));
        }
        if let Some(n) = &self.normalization {
            buffers.push(("input_mean".into(), vec![n.input_mean.len()], encode(&n.input_mean)));
            buffers.push(("input_std".into(), vec![n.input_std.len()], encode(&n.input_std)));
            buffers.push(("output_scale".into(), vec![n.output_scale.len()], encode(&n.output_scale)));
        }
        let mut meta: BTreeMap<String, String> = self.extra.clone();
        let l = &self.layout;
        meta.insert("format".into(), FORMAT.into());
        meta.insert("features".into(), serde_json::to_string(&l.features).expect("strings serialise"));
        meta.insert("history".into(), l.history.to_string());
        meta.insert("dt".into(), format!("{:?}", l.dt));
        meta.insert("hidden".into(), serde_json::to_string(&l.hidden).expect("numbers serialise"));
        meta.insert("activation".into(), "tanh".into());
        meta.insert("outputs".into(), serde_json::to_string(&l.outputs).expect("strings serialise"));
        // The header is written here rather than by `safetensors::serialize`, whose
        // metadata map is a HashMap: its random order would make equal weights
        // give different files. Keys are sorted; the layout is the format's own
        // (u64 header length, JSON header padded with spaces to 8 bytes, data).
        let text = |v: &str| serde_json::to_string(v).expect("strings serialise");
        let mut header = String::from("{\"__metadata__\":{");
        header.push_str(&meta.iter().map(|(k, v)| format!("{}:{}", text(k), text(v))).collect::<Vec<_>>().join(","));
        header.push('}');
        let dtype = match precision {
            Precision::F32 => "F32",
            Precision::F64 => "F64",
        };
        let mut offset = 0;
        let mut sorted: Vec<&(String, Vec<usize>, Vec<u8>)> = buffers.iter().collect();
        sorted.sort_by(|a, b| a.0.cmp(&b.0));
        for (name, shape, data) in &sorted {
            let dims = shape.iter().map(|d| d.to_string()).collect::<Vec<_>>().join(",");
            header.push_str(&format!(
                ",{}:{{\"dtype\":\"{dtype}\",\"shape\":[{dims}],\"data_offsets\":[{offset},{}]}}",
                text(name),
                offset + data.len()
            ));
            offset += data.len();
        }
        header.push('}');
        while header.len() % 8 != 0 {
            header.push(' ');
        }
        let mut out = Vec::with_capacity(8 + header.len() + offset);
        out.extend_from_slice(&(header.len() as u64).to_le_bytes());
        out.extend_from_slice(header.as_bytes());
        for (_, _, data) in sorted {
            out.extend_from_slice(data);
        }
        out
    }

    /// Writes the file (whole or not at all: a temporary beside it is renamed into place).
    pub fn save(&self, path: &Path, precision: Precision) -> Result<(), WeightsError> {
        let file = path.display().to_string();
        let io = |e: std::io::Error| WeightsError::Io { file: file.clone(), message: e.to_string() };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        let tmp = path.with_extension("safetensors.tmp");
        std::fs::write(&tmp, self.to_bytes(precision)).map_err(io)?;
        std::fs::rename(&tmp, path).map_err(io)
    }

    /// Checks that the network was trained for the model's window, period, sizes and
    /// outputs, and that it fits the model's structure: the first-layer columns of
    /// the newest sample's features outside `expected.newest` are zero.
    pub fn check(&self, expected: &ResidualLayout, file: &str) -> Result<(), WeightsError> {
        let mismatch = |what, found: String, exp: String| {
            Err(WeightsError::Mismatch { file: file.to_string(), what, found, expected: exp })
        };
        let (f, e) = (&self.layout, expected);
        if f.features != e.features {
            return mismatch("features", format!("{:?}", f.features), format!("{:?}", e.features));
        }
        if f.history != e.history {
            return mismatch("a history of", format!("{} samples", f.history), format!("{} samples", e.history));
        }
        if (f.dt - e.dt).abs() > 1e-9 * e.dt.abs().max(1.0) {
            return mismatch("a period dt of", format!("{} s", f.dt), format!("{} s", e.dt));
        }
        if f.outputs != e.outputs {
            return mismatch("outputs", format!("{:?}", f.outputs), format!("{:?}", e.outputs));
        }
        if f.hidden != e.hidden {
            return mismatch("hidden layers", format!("{:?}", f.hidden), format!("{:?}", e.hidden));
        }
        // The newest sample's features come first in the input (a folded
        // normalisation only scales a column, so zero stays zero).
        let first = &self.layers[0];
        for (j, feature) in e.features.iter().enumerate().filter(|(_, n)| !e.newest.contains(n)) {
            let magnitude = (0..first.n_out).map(|o| first.w[o * first.n_in + j].abs()).fold(0.0, f64::max);
            if magnitude != 0.0 {
                return Err(WeightsError::MaskedColumn { file: file.to_string(), feature: feature.clone(), magnitude });
            }
        }
        Ok(())
    }

    /// How the network was trained to see its window inside the horizon: the
    /// `window` metadata ([`WindowMode::Held`] when there is none). `file`
    /// names the file in the error for an unknown value.
    pub fn window(&self, file: &str) -> Result<WindowMode, WeightsError> {
        match self.extra.get(WINDOW_KEY) {
            None => Ok(WindowMode::default()),
            Some(v) => v
                .parse()
                .map_err(|UnknownWindowMode(found)| WeightsError::UnknownWindow { file: file.to_string(), found }),
        }
    }

    /// Sets the `window` metadata (kept in [`WeightsFile::extra`]).
    pub fn set_window(&mut self, mode: WindowMode) {
        self.extra.insert(WINDOW_KEY.to_string(), mode.name().to_string());
    }

    /// The layers with the normalisation folded in: the same function of the raw input.
    ///
    /// `net((h - m) / s)` has first layer `W diag(1/s) h + (b - W (m / s))`, and
    /// `c * (W a + b)` has last layer `diag(c) W a + c b`.
    pub fn folded(&self) -> Vec<Layer> {
        let mut layers = self.layers.clone();
        if let Some(n) = &self.normalization {
            let first = &mut layers[0];
            for o in 0..first.n_out {
                let row = &mut first.w[o * first.n_in..(o + 1) * first.n_in];
                let mut shift = 0.0;
                for (w, (std, mean)) in row.iter_mut().zip(n.input_std.iter().zip(&n.input_mean)) {
                    *w /= std;
                    shift += *w * mean;
                }
                first.b[o] -= shift;
            }
            let last = layers.last_mut().expect("at least one layer");
            for o in 0..last.n_out {
                let c = n.output_scale[o];
                for w in &mut last.w[o * last.n_in..(o + 1) * last.n_in] {
                    *w *= c;
                }
                last.b[o] *= c;
            }
        }
        layers
    }

    /// The folded network in the generated crates' flat layout (each layer's
    /// weight rows, then its biases, first layer first).
    pub fn flat(&self) -> Vec<f64> {
        let mut flat = Vec::with_capacity(self.layout.flat_len());
        for l in self.folded() {
            flat.extend_from_slice(&l.w);
            flat.extend_from_slice(&l.b);
        }
        flat
    }

    /// The residual of the raw input `h` (`layout.inputs()` numbers), by plain
    /// loops in f64: the reference every faster evaluation is checked against.
    pub fn forward(&self, h: &[f64]) -> Vec<f64> {
        let mut a = h.to_vec();
        let layers = self.folded();
        for (i, l) in layers.iter().enumerate() {
            let mut z: Vec<f64> =
                (0..l.n_out).map(|o| l.b[o] + (0..l.n_in).map(|j| l.w[o * l.n_in + j] * a[j]).sum::<f64>()).collect();
            if i + 1 < layers.len() {
                z.iter_mut().for_each(|v| *v = v.tanh());
            }
            a = z;
        }
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file() -> WeightsFile {
        let layout = ResidualLayout {
            features: vec!["u".into()],
            history: 1,
            dt: 0.1,
            hidden: vec![2],
            outputs: vec!["surge".into()],
            newest: vec!["u".into()],
        };
        WeightsFile::zeros(layout)
    }

    #[test]
    fn window_mode_names_round_trip_and_default_to_held() {
        for m in WindowMode::ALL {
            assert_eq!(m.name().parse::<WindowMode>(), Ok(m));
        }
        assert_eq!("sliding".parse::<WindowMode>(), Err(UnknownWindowMode("sliding".into())));
        let mut w = file();
        assert_eq!(w.window("w.safetensors").unwrap(), WindowMode::Held);
        w.set_window(WindowMode::Rolling);
        assert_eq!(w.extra.get("window").map(String::as_str), Some("rolling"));
        let back = WeightsFile::from_bytes(&w.to_bytes(Precision::F32), "w.safetensors").unwrap();
        assert_eq!(back.window("w.safetensors").unwrap(), WindowMode::Rolling);
    }

    #[test]
    fn an_unknown_window_names_the_file_and_the_value() {
        let mut w = file();
        w.extra.insert("window".into(), "sliding".into());
        let e = w.window("w.safetensors").unwrap_err();
        assert!(
            matches!(&e, WeightsError::UnknownWindow { file, found } if file == "w.safetensors" && found == "sliding")
        );
        assert_eq!(e.to_string(), "w.safetensors: metadata `window` is `sliding`; `held` or `rolling` expected");
    }
}
