//! A safe reader for the joblib pickles of the reference release (`dgrasp-original/*.pkl`).
//!
//! It interprets exactly the pickle subset those files use — protocol 3 opcodes, dicts, tuples,
//! strings, small ints, numpy scalars (`numpy.core.multiarray.scalar`), numpy dtypes, and joblib's
//! `NumpyArrayWrapper`, whose raw array bytes follow the wrapper in the byte stream — and nothing
//! else. It never imports or calls anything: the four known globals are recognised by name and
//! interpreted here; any other global, opcode or shape is refused with an error naming the byte
//! offset and the opcode.
//!
//! [`parse_torch`] additionally accepts the subset of PyTorch's `torch.save` pickles (the
//! `data.pkl` inside the zip): `collections.OrderedDict`, `torch._utils._rebuild_tensor_v2`,
//! `torch.{Float,Double}Storage` and persistent storage ids; tensors come back as
//! [`TorchTensor`] descriptions whose bytes the caller reads from the zip.

use crate::io::array::Array;

/// An error in a pickle stream: byte offset, opcode (when one was being read) and what was
/// expected.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("byte {offset}{}: {message}", opcode_text(*.opcode))]
pub struct PickleError {
    /// Byte offset of the opcode (or of the data) that failed.
    pub offset: usize,
    /// The opcode byte being interpreted, if any.
    pub opcode: Option<u8>,
    /// What went wrong / what was expected.
    pub message: String,
}

fn opcode_text(op: Option<u8>) -> String {
    match op {
        Some(b) => format!(", opcode 0x{b:02x} ({})", opcode_name(b)),
        None => String::new(),
    }
}

/// The pickle name of an opcode byte (`unknown` for anything outside the supported subset).
fn opcode_name(b: u8) -> &'static str {
    match b {
        0x80 => "PROTO",
        b'}' => "EMPTY_DICT",
        b']' => "EMPTY_LIST",
        b')' => "EMPTY_TUPLE",
        b'q' => "BINPUT",
        b'r' => "LONG_BINPUT",
        b'h' => "BINGET",
        b'j' => "LONG_BINGET",
        b'(' => "MARK",
        b'X' => "BINUNICODE",
        b'c' => "GLOBAL",
        0x81 => "NEWOBJ",
        b'K' => "BININT1",
        b'M' => "BININT2",
        b'J' => "BININT",
        b'G' => "BINFLOAT",
        0x85 => "TUPLE1",
        0x86 => "TUPLE2",
        0x87 => "TUPLE3",
        b't' => "TUPLE",
        0x88 => "NEWTRUE",
        0x89 => "NEWFALSE",
        b'N' => "NONE",
        b'R' => "REDUCE",
        b'b' => "BUILD",
        b's' => "SETITEM",
        b'u' => "SETITEMS",
        b'a' => "APPEND",
        b'e' => "APPENDS",
        b'C' => "SHORT_BINBYTES",
        b'B' => "BINBYTES",
        b'.' => "STOP",
        b'Q' => "BINPERSID",
        _ => "unknown or unsupported opcode",
    }
}

/// The globals the reader recognises (by module and name; nothing is imported).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Global {
    /// `numpy.core.multiarray scalar` (also `numpy._core.multiarray`): builds a numpy scalar.
    NumpyScalar,
    /// `numpy dtype`.
    NumpyDtype,
    /// `numpy ndarray` (the `subclass` field of an array wrapper).
    NumpyNdarray,
    /// `joblib.numpy_pickle NumpyArrayWrapper`.
    ArrayWrapper,
    /// `collections OrderedDict` (torch only): builds an empty dict.
    OrderedDict,
    /// `torch._utils _rebuild_tensor_v2` (torch only).
    TorchRebuildTensor,
    /// `torch FloatStorage` / `torch DoubleStorage` (torch only), with its element type.
    TorchStorage(Dtype),
}

/// A tensor of a torch pickle: which storage (`data/<key>` in the zip), its element type, and
/// the view into it.
#[derive(Clone, Debug, PartialEq)]
pub struct TorchTensor {
    /// Storage key (file `data/<key>` in the checkpoint zip).
    pub key: String,
    /// Element type.
    pub dtype: Dtype,
    /// Offset into the storage (elements).
    pub offset: usize,
    /// Shape.
    pub shape: Vec<usize>,
    /// Strides (elements).
    pub stride: Vec<usize>,
}

/// A numpy dtype: kind (`f`, `i`, `u`, `b`), item size in bytes, byte order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Dtype {
    /// numpy kind character.
    pub kind: u8,
    /// Item size (bytes).
    pub size: usize,
    /// Little-endian (true) or big-endian.
    pub little_endian: bool,
}

/// A value of the pickle subset.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    /// `None`.
    None,
    /// A bool.
    Bool(bool),
    /// An integer (Python int or numpy integer scalar).
    Int(i64),
    /// A float (Python float or numpy float scalar).
    Float(f64),
    /// A string.
    Str(String),
    /// A byte string.
    Bytes(Vec<u8>),
    /// A tuple.
    Tuple(Vec<Value>),
    /// A list.
    List(Vec<Value>),
    /// A dict, in insertion order.
    Dict(Vec<(Value, Value)>),
    /// A numpy array read from the bytes after a joblib wrapper (converted to f64).
    Array(Array),
    /// One of the recognised globals.
    Global(Global),
    /// A numpy dtype.
    Dtype(Dtype),
    /// A joblib array wrapper before its state is applied.
    ArrayWrapper,
    /// A torch storage reference (persistent id): key, element type, element count.
    TorchStorage(String, Dtype, usize),
    /// A torch tensor.
    Tensor(TorchTensor),
}

enum Item {
    Mark,
    /// A value and its nesting depth (an upper bound: 1 + the deepest value an opcode took off
    /// the stack to make or change it).
    Value(Value, u32),
}

/// Deepest nesting of containers a pickle may build (the release's label files nest 3 deep).
/// Deeper values would overflow the stack when dropped or printed.
pub const MAX_DEPTH: u32 = 100;

/// Bytes that memo lookups may copy in all, beyond 16 × the file's own size: a few hundred
/// kilobytes of memo references must not grow into gigabytes.
const MEMO_COPY_ALLOWANCE: usize = 1 << 20;

struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
    op_offset: usize,
    op: u8,
    stack: Vec<Item>,
    memo: std::collections::HashMap<u32, (Value, u32)>,
    torch: bool,
    /// Deepest value taken off the stack by the current opcode.
    popped_depth: u32,
    /// Bytes copied by memo lookups so far, and the most they may copy.
    memo_copied: usize,
    memo_budget: usize,
}

/// Bytes a memo lookup copies (an estimate for the budget; containers are never copied).
fn copy_size(v: &Value) -> usize {
    match v {
        Value::Str(s) => s.len(),
        Value::Bytes(b) => b.len(),
        Value::Tensor(t) => 8 * (t.shape.len() + t.stride.len()) + t.key.len(),
        Value::TorchStorage(key, _, _) => key.len() + 16,
        _ => 16,
    }
}

/// Parses a joblib pickle and returns its top-level value.
pub fn parse_joblib(bytes: &[u8]) -> Result<Value, PickleError> {
    parse(bytes, false)
}

/// Parses the `data.pkl` of a `torch.save` zip (the joblib subset plus torch's tensors).
pub fn parse_torch(bytes: &[u8]) -> Result<Value, PickleError> {
    parse(bytes, true)
}

fn parse(bytes: &[u8], torch: bool) -> Result<Value, PickleError> {
    let mut r = Reader {
        bytes,
        pos: 0,
        op_offset: 0,
        op: 0,
        stack: Vec::new(),
        memo: Default::default(),
        torch,
        popped_depth: 0,
        memo_copied: 0,
        memo_budget: bytes.len().saturating_mul(16) + MEMO_COPY_ALLOWANCE,
    };
    r.run()
}

impl Reader<'_> {
    fn fail<T>(&self, message: impl Into<String>) -> Result<T, PickleError> {
        Err(PickleError {
            offset: self.op_offset,
            opcode: Some(self.op),
            message: message.into(),
        })
    }

    fn take(&mut self, n: usize) -> Result<&[u8], PickleError> {
        match self.pos.checked_add(n) {
            Some(end) if end <= self.bytes.len() => {
                let s = &self.bytes[self.pos..end];
                self.pos = end;
                Ok(s)
            }
            _ => self.fail(format!(
                "truncated: needs {n} more bytes at byte {}, file has {}",
                self.pos,
                self.bytes.len()
            )),
        }
    }

    fn u8(&mut self) -> Result<u8, PickleError> {
        Ok(self.take(1)?[0])
    }

    fn u32(&mut self) -> Result<u32, PickleError> {
        let b = self.take(4)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    fn line(&mut self) -> Result<String, PickleError> {
        let rest = &self.bytes[self.pos..];
        let Some(n) = rest.iter().take(256).position(|&b| b == b'\n') else {
            return self.fail("expected a newline-terminated name within 256 bytes");
        };
        let s = std::str::from_utf8(&rest[..n]).map_err(|_| PickleError {
            offset: self.op_offset,
            opcode: Some(self.op),
            message: "name is not UTF-8".into(),
        })?;
        let s = s.to_string();
        self.pos += n + 1;
        Ok(s)
    }

    fn push(&mut self, v: Value) {
        self.stack.push(Item::Value(v, self.popped_depth + 1));
    }

    fn pop(&mut self) -> Result<Value, PickleError> {
        match self.stack.pop() {
            Some(Item::Value(v, d)) => {
                self.popped_depth = self.popped_depth.max(d);
                Ok(v)
            }
            Some(Item::Mark) => self.fail("expected a value on the stack, found a mark"),
            None => self.fail("stack is empty"),
        }
    }

    fn top_mut(&mut self) -> Result<&mut Value, PickleError> {
        match self.stack.last_mut() {
            Some(Item::Value(v, _)) => Ok(v),
            _ => Err(PickleError {
                offset: self.op_offset,
                opcode: Some(self.op),
                message: "expected a value on top of the stack".into(),
            }),
        }
    }

    fn pop_to_mark(&mut self) -> Result<Vec<Value>, PickleError> {
        let Some(m) = self.stack.iter().rposition(|i| matches!(i, Item::Mark)) else {
            return self.fail("no mark on the stack");
        };
        let items = self.stack.split_off(m + 1);
        self.stack.pop();
        let mut deepest = self.popped_depth;
        let values = items
            .into_iter()
            .map(|i| match i {
                Item::Value(v, d) => {
                    deepest = deepest.max(d);
                    v
                }
                Item::Mark => unreachable!("marks above the last mark cannot exist"),
            })
            .collect();
        self.popped_depth = deepest;
        Ok(values)
    }

    fn pop_n(&mut self, n: usize) -> Result<Vec<Value>, PickleError> {
        let mut v = Vec::with_capacity(n);
        for _ in 0..n {
            v.push(self.pop()?);
        }
        v.reverse();
        Ok(v)
    }

    fn memo_put(&mut self, key: u32) -> Result<(), PickleError> {
        let v = match self.stack.last() {
            Some(Item::Value(v, d)) => (v.clone(), *d),
            _ => return self.fail("nothing to memoise"),
        };
        self.memo.insert(key, v);
        Ok(())
    }

    fn memo_get(&mut self, key: u32) -> Result<(), PickleError> {
        match self.memo.get(&key) {
            Some((Value::Dict(_) | Value::List(_) | Value::Tuple(_) | Value::Array(_), _)) => self
                .fail(format!(
                    "memo key {key} refers to a container: shared containers are not supported"
                )),
            Some((v, d)) => {
                let (v, d) = (v.clone(), *d);
                self.memo_copied = self.memo_copied.saturating_add(copy_size(&v));
                if self.memo_copied > self.memo_budget {
                    return self.fail(format!(
                        "memo lookups copy more than {} bytes for a {}-byte file",
                        self.memo_budget,
                        self.bytes.len()
                    ));
                }
                self.stack.push(Item::Value(v, d));
                Ok(())
            }
            None => self.fail(format!("memo key {key} was never stored")),
        }
    }

    fn run(&mut self) -> Result<Value, PickleError> {
        loop {
            self.op_offset = self.pos;
            self.op = 0;
            let op = match self.bytes.get(self.pos) {
                Some(&b) => b,
                None => {
                    return Err(PickleError {
                        offset: self.pos,
                        opcode: None,
                        message: "truncated: stream ends before STOP".into(),
                    })
                }
            };
            self.op = op;
            self.pos += 1;
            self.popped_depth = 0;
            match op {
                0x80 => {
                    let p = self.u8()?;
                    if p > 3 {
                        return self.fail(format!("pickle protocol {p}: expected 2 or 3"));
                    }
                }
                b'}' => self.push(Value::Dict(Vec::new())),
                b']' => self.push(Value::List(Vec::new())),
                b')' => self.push(Value::Tuple(Vec::new())),
                b'q' => {
                    let k = self.u8()?;
                    self.memo_put(k as u32)?;
                }
                b'r' => {
                    let k = self.u32()?;
                    self.memo_put(k)?;
                }
                b'h' => {
                    let k = self.u8()?;
                    self.memo_get(k as u32)?;
                }
                b'j' => {
                    let k = self.u32()?;
                    self.memo_get(k)?;
                }
                b'(' => self.stack.push(Item::Mark),
                b'X' => {
                    let n = self.u32()? as usize;
                    let b = self.take(n)?.to_vec();
                    match String::from_utf8(b) {
                        Ok(s) => self.push(Value::Str(s)),
                        Err(_) => return self.fail("string is not UTF-8"),
                    }
                }
                b'C' => {
                    let n = self.u8()? as usize;
                    let b = self.take(n)?.to_vec();
                    self.push(Value::Bytes(b));
                }
                b'B' => {
                    let n = self.u32()? as usize;
                    let b = self.take(n)?.to_vec();
                    self.push(Value::Bytes(b));
                }
                b'c' => {
                    let module = self.line()?;
                    let name = self.line()?;
                    let g = match (module.as_str(), name.as_str()) {
                        ("numpy.core.multiarray" | "numpy._core.multiarray", "scalar") => {
                            Global::NumpyScalar
                        }
                        ("numpy", "dtype") => Global::NumpyDtype,
                        ("numpy", "ndarray") => Global::NumpyNdarray,
                        ("joblib.numpy_pickle", "NumpyArrayWrapper") => Global::ArrayWrapper,
                        ("collections", "OrderedDict") if self.torch => Global::OrderedDict,
                        ("torch._utils", "_rebuild_tensor_v2") if self.torch => {
                            Global::TorchRebuildTensor
                        }
                        ("torch", "FloatStorage") if self.torch => Global::TorchStorage(Dtype {
                            kind: b'f',
                            size: 4,
                            little_endian: true,
                        }),
                        ("torch", "DoubleStorage") if self.torch => Global::TorchStorage(Dtype {
                            kind: b'f',
                            size: 8,
                            little_endian: true,
                        }),
                        _ => {
                            return self.fail(format!(
                                "global '{module}.{name}' is not allowed: expected numpy \
                                 scalar/dtype/ndarray or joblib NumpyArrayWrapper"
                            ))
                        }
                    };
                    self.push(Value::Global(g));
                }
                b'K' => {
                    let v = self.u8()?;
                    self.push(Value::Int(v as i64));
                }
                b'M' => {
                    let b = self.take(2)?;
                    let v = u16::from_le_bytes([b[0], b[1]]);
                    self.push(Value::Int(v as i64));
                }
                b'J' => {
                    let v = self.u32()? as i32;
                    self.push(Value::Int(v as i64));
                }
                b'G' => {
                    let b = self.take(8)?;
                    let mut a = [0u8; 8];
                    a.copy_from_slice(b);
                    self.push(Value::Float(f64::from_be_bytes(a)));
                }
                0x85..=0x87 => {
                    let items = self.pop_n((op - 0x84) as usize)?;
                    self.push(Value::Tuple(items));
                }
                b't' => {
                    let items = self.pop_to_mark()?;
                    self.push(Value::Tuple(items));
                }
                0x88 => self.push(Value::Bool(true)),
                0x89 => self.push(Value::Bool(false)),
                b'N' => self.push(Value::None),
                b'Q' if self.torch => {
                    let pid = self.pop()?;
                    let v = self.persistent_storage(pid)?;
                    self.push(v);
                }
                b'R' => {
                    let args = self.pop()?;
                    let callable = self.pop()?;
                    let v = self.reduce(callable, args)?;
                    self.push(v);
                }
                0x81 => {
                    let args = self.pop()?;
                    let cls = self.pop()?;
                    match (cls, args) {
                        (Value::Global(Global::ArrayWrapper), Value::Tuple(a)) if a.is_empty() => {
                            self.push(Value::ArrayWrapper)
                        }
                        (c, _) => {
                            return self.fail(format!(
                                "NEWOBJ of {c:?}: only joblib NumpyArrayWrapper with no \
                                 arguments is allowed"
                            ))
                        }
                    }
                }
                b'b' => {
                    let state = self.pop()?;
                    self.build(state)?;
                }
                b's' => {
                    let v = self.pop()?;
                    let k = self.pop()?;
                    self.dict_insert(vec![k, v])?;
                }
                b'u' => {
                    let items = self.pop_to_mark()?;
                    if items.len() % 2 != 0 {
                        return self.fail("SETITEMS with an odd number of items");
                    }
                    self.dict_insert(items)?;
                }
                b'a' => {
                    let v = self.pop()?;
                    self.list_extend(vec![v])?;
                }
                b'e' => {
                    let items = self.pop_to_mark()?;
                    self.list_extend(items)?;
                }
                b'.' => {
                    let v = self.pop()?;
                    if !self.stack.is_empty() {
                        return self.fail("STOP with values left on the stack");
                    }
                    if self.pos != self.bytes.len() {
                        return self.fail(format!(
                            "{} trailing bytes after STOP",
                            self.bytes.len() - self.pos
                        ));
                    }
                    return Ok(v);
                }
                _ => return self.fail("opcode not in the supported pickle subset"),
            }
            self.bound_depth()?;
        }
    }

    /// After an opcode: a value it changed in place (APPEND, SETITEM, BUILD, …) is at least
    /// one deeper than what it took off the stack; no value may nest deeper than
    /// [`MAX_DEPTH`].
    fn bound_depth(&mut self) -> Result<(), PickleError> {
        let popped = self.popped_depth;
        if let Some(Item::Value(_, d)) = self.stack.last_mut() {
            if popped > 0 {
                *d = (*d).max(popped + 1);
            }
            if *d > MAX_DEPTH {
                return self.fail(format!(
                    "values nest more than {MAX_DEPTH} deep: expected a label file or a checkpoint"
                ));
            }
        }
        Ok(())
    }

    fn dict_insert(&mut self, items: Vec<Value>) -> Result<(), PickleError> {
        let Value::Dict(d) = self.top_mut()? else {
            return self.fail("SETITEM(S) target is not a dict");
        };
        let mut it = items.into_iter();
        while let (Some(k), Some(v)) = (it.next(), it.next()) {
            d.push((k, v));
        }
        Ok(())
    }

    fn list_extend(&mut self, items: Vec<Value>) -> Result<(), PickleError> {
        let Value::List(l) = self.top_mut()? else {
            return self.fail("APPEND(S) target is not a list");
        };
        l.extend(items);
        Ok(())
    }

    /// A torch persistent id: `('storage', StorageType, key, location, numel)`.
    fn persistent_storage(&self, pid: Value) -> Result<Value, PickleError> {
        match pid {
            Value::Tuple(t) => match t.as_slice() {
                [Value::Str(tag), Value::Global(Global::TorchStorage(dt)), Value::Str(key), Value::Str(_), Value::Int(n)]
                    if tag == "storage" && *n >= 0 =>
                {
                    Ok(Value::TorchStorage(key.clone(), *dt, *n as usize))
                }
                _ => self.fail(
                    "persistent id: expected ('storage', torch storage type, key, location, numel)",
                ),
            },
            _ => self.fail("persistent id is not a tuple"),
        }
    }

    fn reduce(&mut self, callable: Value, args: Value) -> Result<Value, PickleError> {
        let Value::Tuple(args) = args else {
            return self.fail("REDUCE arguments are not a tuple");
        };
        let dims = |v: &Value| -> Option<Vec<usize>> {
            match v {
                Value::Tuple(t) => t
                    .iter()
                    .map(|x| match x {
                        Value::Int(i) if *i >= 0 => Some(*i as usize),
                        _ => None,
                    })
                    .collect(),
                _ => None,
            }
        };
        match (callable, args.as_slice()) {
            (Value::Global(Global::OrderedDict), []) => Ok(Value::Dict(Vec::new())),
            (
                Value::Global(Global::TorchRebuildTensor),
                [Value::TorchStorage(key, dtype, numel), Value::Int(offset), shape, stride, Value::Bool(_), _],
            ) => {
                let (Some(shape), Some(stride)) = (dims(shape), dims(stride)) else {
                    return self.fail("tensor shape and stride must be tuples of sizes");
                };
                if shape.len() != stride.len() || *offset < 0 {
                    return self.fail("tensor shape, stride and offset do not agree");
                }
                let last = *offset as usize
                    + shape
                        .iter()
                        .zip(&stride)
                        .map(|(n, s)| n.saturating_sub(1) * s)
                        .sum::<usize>();
                if shape.iter().all(|&n| n > 0) && last >= *numel {
                    return self.fail(format!(
                        "tensor view reaches element {last} of a storage of {numel}"
                    ));
                }
                Ok(Value::Tensor(TorchTensor {
                    key: key.clone(),
                    dtype: *dtype,
                    offset: *offset as usize,
                    shape,
                    stride,
                }))
            }
            (
                Value::Global(Global::NumpyDtype),
                [Value::Str(descr), Value::Bool(_), Value::Bool(_)],
            ) => Ok(Value::Dtype(self.parse_dtype(descr)?)),
            (Value::Global(Global::NumpyScalar), [Value::Dtype(dt), Value::Bytes(b)]) => {
                if b.len() != dt.size {
                    return self.fail(format!(
                        "numpy scalar of {} bytes for a dtype of {} bytes",
                        b.len(),
                        dt.size
                    ));
                }
                Ok(match dt.kind {
                    b'f' => Value::Float(decode(dt, b)[0]),
                    _ => Value::Int(decode(dt, b)[0] as i64),
                })
            }
            (c, a) => self.fail(format!(
                "REDUCE of {c:?} with {} arguments: only numpy dtype(str, bool, bool) and \
                 numpy scalar(dtype, bytes) are allowed",
                a.len()
            )),
        }
    }

    fn parse_dtype(&self, descr: &str) -> Result<Dtype, PickleError> {
        let b = descr.as_bytes();
        let kind = b.first().copied().unwrap_or(0);
        let size: usize = descr.get(1..).and_then(|s| s.parse().ok()).unwrap_or(0);
        let ok = matches!(
            (kind, size),
            (b'f', 4 | 8) | (b'i', 1 | 2 | 4 | 8) | (b'u', 1 | 2 | 4 | 8) | (b'b', 1)
        );
        if !ok {
            return self.fail(format!(
                "dtype '{descr}': expected f4, f8, i1..i8, u1..u8 or b1"
            ));
        }
        Ok(Dtype {
            kind,
            size,
            little_endian: true,
        })
    }

    fn build(&mut self, state: Value) -> Result<(), PickleError> {
        let top = std::mem::replace(self.top_mut()?, Value::None);
        let built = match top {
            Value::Dtype(mut dt) => {
                let Value::Tuple(s) = &state else {
                    return self.fail("dtype state is not a tuple");
                };
                match s.get(1) {
                    Some(Value::Str(o)) if o == "<" || o == "|" || o == "=" => {
                        dt.little_endian = true
                    }
                    Some(Value::Str(o)) if o == ">" => dt.little_endian = false,
                    _ => {
                        return self.fail("dtype state: expected a byte order '<', '>', '|' or '='")
                    }
                }
                Value::Dtype(dt)
            }
            Value::ArrayWrapper => Value::Array(self.read_wrapped_array(state)?),
            // A torch state dict's attributes (its `_metadata`): dropped, the items stay.
            Value::Dict(items) if self.torch && matches!(state, Value::Dict(_)) => {
                Value::Dict(items)
            }
            other => {
                return self.fail(format!(
                    "BUILD on {other:?}: only dtypes and array wrappers"
                ))
            }
        };
        *self.top_mut()? = built;
        Ok(())
    }

    fn read_wrapped_array(&mut self, state: Value) -> Result<Array, PickleError> {
        let Value::Dict(fields) = state else {
            return self.fail("array wrapper state is not a dict");
        };
        let (mut shape, mut dtype, mut order, mut align) = (None, None, None, None);
        for (k, v) in fields {
            let Value::Str(k) = k else {
                return self.fail("array wrapper state key is not a string");
            };
            match (k.as_str(), v) {
                ("shape", Value::Tuple(dims)) => {
                    let mut s = Vec::with_capacity(dims.len());
                    for d in dims {
                        match d {
                            Value::Int(d) if d >= 0 => s.push(d as usize),
                            _ => return self.fail("array shape: expected non-negative ints"),
                        }
                    }
                    shape = Some(s);
                }
                ("dtype", Value::Dtype(d)) => dtype = Some(d),
                ("order", Value::Str(o)) => order = Some(o),
                ("subclass", Value::Global(Global::NumpyNdarray)) => {}
                ("allow_mmap", Value::Bool(_)) => {}
                ("numpy_array_alignment_bytes", Value::Int(a)) => align = Some(a),
                ("numpy_array_alignment_bytes", Value::None) => {}
                (k, v) => {
                    return self.fail(format!(
                        "array wrapper field '{k}' = {v:?} is not understood"
                    ))
                }
            }
        }
        let (Some(shape), Some(dtype), Some(order)) = (shape, dtype, order) else {
            return self.fail("array wrapper lacks 'shape', 'dtype' or 'order'");
        };
        if order != "C" && shape.len() > 1 {
            return self.fail(format!("array order '{order}': only C order is supported"));
        }
        if align.is_some() {
            let pad = self.u8()? as usize;
            self.take(pad)?;
        }
        let count = shape
            .iter()
            .try_fold(1usize, |a, &d| a.checked_mul(d))
            .and_then(|c| c.checked_mul(dtype.size));
        let Some(nbytes) = count else {
            return self.fail(format!("array shape {shape:?} overflows"));
        };
        let data = decode(&dtype, self.take(nbytes)?);
        Ok(Array { shape, data })
    }
}

/// Decodes raw numpy bytes of a dtype into f64 values.
fn decode(dt: &Dtype, bytes: &[u8]) -> Vec<f64> {
    bytes
        .chunks_exact(dt.size)
        .map(|c| {
            let mut a = [0u8; 8];
            if dt.little_endian {
                a[..dt.size].copy_from_slice(c);
            } else {
                for (i, &b) in c.iter().rev().enumerate() {
                    a[i] = b;
                }
            }
            let raw = u64::from_le_bytes(a);
            let signed = |bits: u32| ((raw << (64 - bits)) as i64 >> (64 - bits)) as f64;
            match (dt.kind, dt.size) {
                (b'f', 8) => f64::from_bits(raw),
                (b'f', _) => f32::from_bits(raw as u32) as f64,
                (b'i', s) => signed(8 * s as u32),
                _ => raw as f64,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deep_nesting_and_memo_amplification_are_errors_not_crashes() {
        // 200,000 nested one-tuples: (((…(7,)…),),) — refused at MAX_DEPTH, no stack overflow.
        let mut s = vec![0x80, 3, b'K', 7];
        s.extend(std::iter::repeat_n(0x85u8, 200_000));
        s.push(b'.');
        let e = parse_joblib(&s).unwrap_err();
        assert!(e.message.contains("nest more than"), "{e}");
        // A depth within the limit parses.
        let mut ok = vec![0x80, 3, b'K', 7];
        ok.extend(std::iter::repeat_n(0x85u8, 50));
        ok.push(b'.');
        assert!(parse_joblib(&ok).is_ok());
        // A 64 kB string memoised once and fetched 40,000 times in a list: 2.6 GB of copies
        // from a 150 kB file, refused once the copies pass 16 × the file.
        let mut s = vec![0x80, 3, b']', b'(', b'X'];
        s.extend((65_536u32).to_le_bytes());
        s.extend(std::iter::repeat_n(b'x', 65_536));
        s.extend([b'q', 0]);
        for _ in 0..40_000 {
            s.extend([b'h', 0]);
        }
        s.extend([b'e', b'.']);
        let e = parse_joblib(&s).unwrap_err();
        assert!(e.message.contains("memo lookups copy more than"), "{e}");
    }

    /// A hand-assembled joblib stream: {'a': int32 array [1, -2], 'b': 7}.
    fn tiny_stream() -> Vec<u8> {
        let mut s = vec![0x80, 3, b'}', b'q', 0, b'('];
        s.push(b'X');
        s.extend(1u32.to_le_bytes());
        s.push(b'a');
        s.extend(b"cjoblib.numpy_pickle\nNumpyArrayWrapper\n");
        s.extend([b')', 0x81, b'}', b'(']);
        for key in ["subclass", "shape", "order", "dtype"] {
            s.push(b'X');
            s.extend((key.len() as u32).to_le_bytes());
            s.extend(key.as_bytes());
            match key {
                "subclass" => s.extend(b"cnumpy\nndarray\n"),
                "shape" => s.extend([b'K', 2, 0x85]),
                "order" => s.extend([b'X', 1, 0, 0, 0, b'C']),
                _ => {
                    s.extend(b"cnumpy\ndtype\n");
                    s.extend([b'X', 2, 0, 0, 0, b'i', b'4', 0x89, 0x88, 0x87, b'R']);
                    s.extend([b'(', b'K', 3, b'X', 1, 0, 0, 0, b'<', b'N', b't', b'b']);
                }
            }
        }
        s.extend([b'u', b'b']);
        s.extend(1i32.to_le_bytes());
        s.extend((-2i32).to_le_bytes());
        s.extend([b'X', 1, 0, 0, 0, b'b', b'K', 7, b'u', b'.']);
        s
    }

    #[test]
    fn reads_a_hand_assembled_stream() {
        let v = parse_joblib(&tiny_stream()).unwrap();
        let Value::Dict(d) = v else { panic!("{v:?}") };
        assert_eq!(d.len(), 2);
        assert_eq!(
            d[0].1,
            Value::Array(Array {
                shape: vec![2],
                data: vec![1.0, -2.0]
            })
        );
        assert_eq!(d[1], (Value::Str("b".into()), Value::Int(7)));
    }

    #[test]
    fn refuses_unknown_globals_naming_offset_and_opcode() {
        let mut s = vec![0x80, 3];
        s.extend(b"cos\nsystem\n");
        let e = parse_joblib(&s).unwrap_err();
        assert_eq!((e.offset, e.opcode), (2, Some(b'c')));
        assert!(e.to_string().contains("os.system"), "{e}");
        assert!(e.to_string().contains("GLOBAL"), "{e}");
    }

    #[test]
    fn refuses_unsupported_opcodes() {
        let e = parse_joblib(&[0x80, 3, 0x95]).unwrap_err();
        assert_eq!((e.offset, e.opcode), (2, Some(0x95)));
    }

    #[test]
    fn every_truncation_is_an_error() {
        let s = tiny_stream();
        for n in 0..s.len() {
            assert!(parse_joblib(&s[..n]).is_err(), "prefix of {n} bytes");
        }
    }

    #[test]
    fn random_bytes_and_mutations_never_panic() {
        let base = tiny_stream();
        let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        for _ in 0..20_000 {
            let mut s = base.clone();
            for _ in 0..1 + next() % 4 {
                let i = (next() as usize) % s.len();
                s[i] = next() as u8;
            }
            let _ = parse_joblib(&s);
            let random: Vec<u8> = (0..next() % 64).map(|_| next() as u8).collect();
            let _ = parse_joblib(&random);
        }
    }
}
