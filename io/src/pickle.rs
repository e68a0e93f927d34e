//! Python pickles of plain data and NumPy arrays: the reference's pair lists (`3DMatch.pkl`,
//! `train_info.pkl`: a dict of `src`, `tgt`, `rot`, `trans`, `overlap`) and its fragments (`cloud_bin_K.pth`:
//! a NumPy array saved with `torch.save`, a zip archive holding `data.pkl`).
//!
//! Only data is decoded, nothing is executed: the opcodes of protocols 0-5 that build None, bools, ints,
//! floats, strings, bytes, lists, tuples, dicts and sets, plus the three calls NumPy and Python's bytes
//! encoding make (`numpy.core.multiarray._reconstruct` with its state, `numpy.dtype`, `_codecs.encode`) and
//! protocol 5's `numpy.core.numeric._frombuffer`. Any other call is kept as an opaque [`PyObject::Object`].
//! Containers are built in an arena and referenced by index, so a memoised list that is filled later (what
//! the pickler writes) is seen with its contents everywhere.
//!
//! Why our own: the official `.pth` checkpoints are read with burn's reader (`burn::store::PytorchStore`), but
//! that reader leaves NumPy arrays undecoded, and the pair lists and fragments are NumPy arrays (the test
//! `burns_reader_leaves_the_numpy_arrays_this_one_reads` pins it).

use std::io::Read;
use std::path::Path;

use super::error::{Fault, IoError, read_file};
use super::npy::{NpyArray, decode_raw};

/// A decoded pickle value.
#[derive(Clone, Debug, PartialEq)]
pub enum PyObject {
    /// `None`.
    None,
    /// `True` / `False`.
    Bool(bool),
    /// An int (up to 64 bits).
    Int(i64),
    /// A float.
    Float(f64),
    /// A str.
    Str(String),
    /// A bytes or bytearray (or a Python 2 str).
    Bytes(Vec<u8>),
    /// A list.
    List(Vec<PyObject>),
    /// A tuple.
    Tuple(Vec<PyObject>),
    /// A dict, in insertion order.
    Dict(Vec<(PyObject, PyObject)>),
    /// A set or frozenset.
    Set(Vec<PyObject>),
    /// A NumPy array.
    Array(NpyArray),
    /// A module-level name (class or function) that was referenced but not called.
    Global(String),
    /// Any other object: what built it and the state it was given.
    Object {
        /// `module.name` of the callable.
        class: String,
        /// Its arguments.
        args: Box<PyObject>,
        /// The `BUILD` state, `None` when there was none.
        state: Box<PyObject>,
    },
}

impl PyObject {
    /// The value of `key` in a dict with string keys.
    pub fn get(&self, key: &str) -> Option<&PyObject> {
        match self {
            PyObject::Dict(items) => {
                items.iter().find(|(k, _)| matches!(k, PyObject::Str(s) if s == key)).map(|(_, v)| v)
            }
            _ => None,
        }
    }

    /// A short name of the variant, for error messages.
    pub fn kind(&self) -> &'static str {
        match self {
            PyObject::None => "None",
            PyObject::Bool(_) => "bool",
            PyObject::Int(_) => "int",
            PyObject::Float(_) => "float",
            PyObject::Str(_) => "str",
            PyObject::Bytes(_) => "bytes",
            PyObject::List(_) => "list",
            PyObject::Tuple(_) => "tuple",
            PyObject::Dict(_) => "dict",
            PyObject::Set(_) => "set",
            PyObject::Array(_) => "numpy array",
            PyObject::Global(_) => "global",
            PyObject::Object { .. } => "object",
        }
    }
}

/// One arena node: children are arena indices.
#[derive(Clone, Debug)]
enum Node {
    Value(PyObject),
    List(Vec<usize>),
    Tuple(Vec<usize>),
    Dict(Vec<(usize, usize)>),
    Set(Vec<usize>),
    Global(String),
    /// `numpy.dtype(descr)`; the byte order comes with its BUILD state.
    Dtype(String),
    /// `_reconstruct(ndarray, ...)` before its BUILD state.
    EmptyArray,
    Object {
        class: String,
        args: usize,
        state: Option<usize>,
    },
}

/// Stack entry: a mark or an arena reference.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Slot {
    Mark,
    Ref(usize),
}

struct Machine<'a> {
    data: &'a [u8],
    pos: usize,
    arena: Vec<Node>,
    stack: Vec<Slot>,
    memo: std::collections::HashMap<u64, usize>,
    /// What resolving may still build: memo references copy shared subtrees, so a small hostile pickle
    /// could otherwise expand exponentially ("billion laughs"). One unit per value, one per 16 array elements.
    budget: std::cell::Cell<usize>,
}

/// Decodes one pickle from the start of `bytes`.
pub fn decode_pickle(bytes: &[u8], source: &Path) -> Result<PyObject, IoError> {
    decode(bytes).map_err(|f| f.at(source))
}

/// Reads a `.pkl` file.
pub fn read_pickle(path: impl AsRef<Path>) -> Result<PyObject, IoError> {
    let path = path.as_ref();
    decode_pickle(&read_file(path)?, path)
}

/// Reads the object saved by `torch.save` in its zip format (PyTorch >= 1.6): the archive member ending in
/// `data.pkl`. Tensors (persistent ids into the archive's storages) are refused; NumPy arrays and plain data,
/// what the reference's fragment files hold, are decoded.
pub fn read_torch_pickle(path: impl AsRef<Path>) -> Result<PyObject, IoError> {
    let path = path.as_ref();
    let bytes = read_file(path)?;
    if !bytes.starts_with(b"PK") {
        return Err(IoError::Unsupported {
            path: path.to_path_buf(),
            reason: "not a zip archive: only the zip format of torch.save (PyTorch >= 1.6) is read".into(),
        });
    }
    let archive_error =
        |e: &dyn std::fmt::Display| IoError::Archive { path: path.to_path_buf(), reason: e.to_string() };
    let mut archive = zip::ZipArchive::new(std::io::Cursor::new(&bytes)).map_err(|e| archive_error(&e))?;
    let names: Vec<String> = archive.file_names().filter_map(Result::ok).map(|n| n.to_string()).collect();
    let name = names.iter().find(|n| *n == "data.pkl" || n.ends_with("/data.pkl")).ok_or_else(|| {
        IoError::MissingMember { path: path.to_path_buf(), name: "data.pkl".into(), available: names.join(", ") }
    })?;
    let mut member = archive.by_name(name).map_err(|e| archive_error(&e))?;
    let mut pickle = Vec::new();
    member.read_to_end(&mut pickle).map_err(|e| archive_error(&e))?;
    decode_pickle(&pickle, path)
}

fn truncated(what: &str) -> Fault {
    Fault::Truncated(format!("pickle ends inside {what}"))
}

fn decode(data: &[u8]) -> Result<PyObject, Fault> {
    let budget = std::cell::Cell::new(1_000_000 + 8 * data.len());
    let mut m = Machine { data, pos: 0, arena: Vec::new(), stack: Vec::new(), memo: Default::default(), budget };
    let top = m.run()?;
    m.resolve(top, 0)
}

impl Machine<'_> {
    fn take(&mut self, n: usize, what: &str) -> Result<&[u8], Fault> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.data.len()).ok_or_else(|| truncated(what))?;
        let s = &self.data[self.pos..end];
        self.pos = end;
        Ok(s)
    }

    fn uint(&mut self, n: usize, what: &str) -> Result<u64, Fault> {
        let b = self.take(n, what)?;
        Ok(b.iter().rev().fold(0u64, |acc, &x| (acc << 8) | u64::from(x)))
    }

    fn line(&mut self, what: &str) -> Result<String, Fault> {
        let rest = &self.data[self.pos..];
        let n = rest.iter().position(|&b| b == b'\n').ok_or_else(|| truncated(what))?;
        let s = String::from_utf8_lossy(&rest[..n]).into_owned();
        self.pos += n + 1;
        Ok(s)
    }

    fn sized(&mut self, n: u64, what: &str) -> Result<Vec<u8>, Fault> {
        let n = usize::try_from(n).map_err(|_| truncated(what))?;
        Ok(self.take(n, what)?.to_vec())
    }

    fn push(&mut self, node: Node) {
        self.arena.push(node);
        self.stack.push(Slot::Ref(self.arena.len() - 1));
    }

    fn pop(&mut self) -> Result<usize, Fault> {
        match self.stack.pop() {
            Some(Slot::Ref(i)) => Ok(i),
            Some(Slot::Mark) => Err(Fault::Data("unexpected mark on the pickle stack".into())),
            None => Err(Fault::Data("pickle stack underflow".into())),
        }
    }

    fn top(&self) -> Result<usize, Fault> {
        match self.stack.last() {
            Some(Slot::Ref(i)) => Ok(*i),
            _ => Err(Fault::Data("pickle stack underflow".into())),
        }
    }

    /// Pops everything down to the last mark (which is removed too).
    fn pop_mark(&mut self) -> Result<Vec<usize>, Fault> {
        let at = self
            .stack
            .iter()
            .rposition(|s| *s == Slot::Mark)
            .ok_or_else(|| Fault::Data("pickle has no mark to pop to".into()))?;
        let items = self.stack.split_off(at + 1).into_iter().map(|s| match s {
            Slot::Ref(i) => i,
            Slot::Mark => unreachable!("the last mark is at `at`"),
        });
        let items = items.collect();
        self.stack.pop();
        Ok(items)
    }

    fn value(&mut self, v: PyObject) {
        self.push(Node::Value(v));
    }

    fn run(&mut self) -> Result<usize, Fault> {
        loop {
            let op = self.take(1, "an opcode")?[0];
            if op == b'.' {
                return self.pop();
            }
            let known = self.framing(op)?
                || self.number(op)?
                || self.string_or_bytes(op)?
                || self.container(op)?
                || self.object(op)?
                || self.memo_op(op)?;
            if !known {
                return Err(Fault::Unsupported(format!("pickle opcode {op:#04x} at byte {}", self.pos - 1)));
            }
        }
    }

    /// The protocol, framing and stack opcodes (PROTO, FRAME, MARK, POP, POP_MARK, DUP, buffers).
    /// Returns whether `op` is one of them.
    fn framing(&mut self, op: u8) -> Result<bool, Fault> {
        match op {
            0x80 => {
                let proto = self.take(1, "PROTO")?[0];
                if proto > 5 {
                    return Err(Fault::Unsupported(format!("pickle protocol {proto}")));
                }
            }
            0x95 => {
                self.take(8, "FRAME")?;
            }
            b'(' => self.stack.push(Slot::Mark),
            b'0' => {
                self.stack.pop().ok_or_else(|| Fault::Data("POP on an empty stack".into()))?;
            }
            b'1' => {
                self.pop_mark()?;
            }
            b'2' => {
                let t = self.top()?;
                self.stack.push(Slot::Ref(t));
            }
            0x98 => {} // READONLY_BUFFER: in-band buffers are plain bytes here.
            0x97 => return Err(Fault::Unsupported("out-of-band buffers (pickle protocol 5 NEXT_BUFFER)".into())),
            _ => return Ok(false),
        }
        Ok(true)
    }

    /// The opcodes that push one number: None, booleans, ints, floats.
    /// Returns whether `op` is one of them.
    fn number(&mut self, op: u8) -> Result<bool, Fault> {
        match op {
            b'N' => self.value(PyObject::None),
            0x88 => self.value(PyObject::Bool(true)),
            0x89 => self.value(PyObject::Bool(false)),
            b'J' => {
                let v = self.uint(4, "BININT")? as u32 as i32;
                self.value(PyObject::Int(v.into()));
            }
            b'K' => {
                let v = self.uint(1, "BININT1")?;
                self.value(PyObject::Int(v as i64));
            }
            b'M' => {
                let v = self.uint(2, "BININT2")?;
                self.value(PyObject::Int(v as i64));
            }
            0x8a | 0x8b => {
                let n = if op == 0x8a { self.uint(1, "LONG1")? } else { self.uint(4, "LONG4")? };
                let b = self.sized(n, "LONG1")?;
                if b.len() > 8 {
                    return Err(Fault::Unsupported(format!("an int of {} bytes", b.len())));
                }
                // Little-endian two's complement, sign-extended.
                let neg = b.last().is_some_and(|&x| x & 0x80 != 0);
                let mut raw = [if neg { 0xff } else { 0 }; 8];
                raw[..b.len()].copy_from_slice(&b);
                self.value(PyObject::Int(i64::from_le_bytes(raw)));
            }
            b'I' | b'L' => {
                let s = self.line("INT")?;
                let s = s.trim_end_matches('L');
                let v = match s {
                    "00" => PyObject::Bool(false),
                    "01" => PyObject::Bool(true),
                    _ => PyObject::Int(s.parse().map_err(|_| Fault::Data(format!("bad int literal {s:?}")))?),
                };
                self.value(v);
            }
            b'G' => {
                let b = self.take(8, "BINFLOAT")?;
                let v = f64::from_be_bytes(b.try_into().expect("8 bytes"));
                self.value(PyObject::Float(v));
            }
            b'F' => {
                let s = self.line("FLOAT")?;
                self.value(PyObject::Float(s.parse().map_err(|_| Fault::Data(format!("bad float literal {s:?}")))?));
            }
            _ => return Ok(false),
        }
        Ok(true)
    }

    /// The opcodes that push a string or bytes.
    /// Returns whether `op` is one of them.
    fn string_or_bytes(&mut self, op: u8) -> Result<bool, Fault> {
        match op {
            b'X' | 0x8c | 0x8d => {
                let n = match op {
                    b'X' => self.uint(4, "BINUNICODE")?,
                    0x8c => self.uint(1, "SHORT_BINUNICODE")?,
                    _ => self.uint(8, "BINUNICODE8")?,
                };
                let b = self.sized(n, "a string")?;
                let s = String::from_utf8(b).map_err(|_| Fault::Data("a pickled str is not UTF-8".into()))?;
                self.value(PyObject::Str(s));
            }
            b'V' => {
                let s = self.line("UNICODE")?;
                self.value(PyObject::Str(s));
            }
            b'T' | b'U' | b'B' | b'C' | 0x8e | 0x96 => {
                let n = match op {
                    b'T' | b'B' => self.uint(4, "BINBYTES")?,
                    b'U' | b'C' => self.uint(1, "SHORT_BINBYTES")?,
                    _ => self.uint(8, "BINBYTES8")?,
                };
                let b = self.sized(n, "bytes")?;
                self.value(PyObject::Bytes(b));
            }
            _ => return Ok(false),
        }
        Ok(true)
    }

    /// The opcodes that make or fill a list, tuple, dict or set.
    /// Returns whether `op` is one of them.
    fn container(&mut self, op: u8) -> Result<bool, Fault> {
        match op {
            b']' => self.push(Node::List(Vec::new())),
            b'l' => {
                let items = self.pop_mark()?;
                self.push(Node::List(items));
            }
            b')' => self.push(Node::Tuple(Vec::new())),
            b't' => {
                let items = self.pop_mark()?;
                self.push(Node::Tuple(items));
            }
            0x85..=0x87 => {
                let n = usize::from(op - 0x84);
                let mut items = (0..n).map(|_| self.pop()).collect::<Result<Vec<_>, _>>()?;
                items.reverse();
                self.push(Node::Tuple(items));
            }
            b'}' => self.push(Node::Dict(Vec::new())),
            b'd' => {
                let items = self.pop_mark()?;
                let pairs = pairs_of(&items)?;
                self.push(Node::Dict(pairs));
            }
            0x8f => self.push(Node::Set(Vec::new())),
            0x91 => {
                let items = self.pop_mark()?;
                self.push(Node::Set(items));
            }
            b'a' => {
                let v = self.pop()?;
                let l = self.top()?;
                self.extend(l, vec![v])?;
            }
            b'e' | 0x90 => {
                let items = self.pop_mark()?;
                let l = self.top()?;
                self.extend(l, items)?;
            }
            b's' => {
                let v = self.pop()?;
                let k = self.pop()?;
                let d = self.top()?;
                self.set_items(d, vec![(k, v)])?;
            }
            b'u' => {
                let items = self.pop_mark()?;
                let pairs = pairs_of(&items)?;
                let d = self.top()?;
                self.set_items(d, pairs)?;
            }
            _ => return Ok(false),
        }
        Ok(true)
    }

    /// The opcodes of objects: globals, calls (REDUCE, NEWOBJ, NEWOBJ_EX), BUILD, persistent ids.
    /// Returns whether `op` is one of them.
    fn object(&mut self, op: u8) -> Result<bool, Fault> {
        match op {
            b'c' => {
                let module = self.line("GLOBAL")?;
                let name = self.line("GLOBAL")?;
                self.push(Node::Global(format!("{module}.{name}")));
            }
            0x93 => {
                let name = self.pop()?;
                let module = self.pop()?;
                let (module, name) = (self.text(module)?, self.text(name)?);
                self.push(Node::Global(format!("{module}.{name}")));
            }
            b'R' | 0x81 => {
                let args = self.pop()?;
                let func = self.pop()?;
                let node = self.call(func, args)?;
                self.push(node);
            }
            0x92 => {
                let _kwargs = self.pop()?;
                let args = self.pop()?;
                let class = self.pop()?;
                let node = self.call(class, args)?;
                self.push(node);
            }
            b'b' => {
                let state = self.pop()?;
                let obj = self.top()?;
                self.build(obj, state)?;
            }
            b'P' | b'Q' => {
                return Err(Fault::Unsupported(
                    "persistent ids (torch tensors): save NumPy arrays, or load the file as a checkpoint".into(),
                ));
            }
            _ => return Ok(false),
        }
        Ok(true)
    }

    /// The memo's opcodes: PUT, BINPUT, LONG_BINPUT, MEMOIZE, GET, BINGET, LONG_BINGET.
    /// Returns whether `op` is one of them.
    fn memo_op(&mut self, op: u8) -> Result<bool, Fault> {
        match op {
            b'p' => {
                let id = self.line("PUT")?.parse().map_err(|_| Fault::Data("bad PUT index".into()))?;
                let t = self.top()?;
                self.memo.insert(id, t);
            }
            b'q' | b'r' => {
                let id = if op == b'q' { self.uint(1, "BINPUT")? } else { self.uint(4, "LONG_BINPUT")? };
                let t = self.top()?;
                self.memo.insert(id, t);
            }
            0x94 => {
                let t = self.top()?;
                let id = self.memo.len() as u64;
                self.memo.insert(id, t);
            }
            b'g' | b'h' | b'j' => {
                let id = match op {
                    b'g' => self.line("GET")?.parse().map_err(|_| Fault::Data("bad GET index".into()))?,
                    b'h' => self.uint(1, "BINGET")?,
                    _ => self.uint(4, "LONG_BINGET")?,
                };
                let t = *self
                    .memo
                    .get(&id)
                    .ok_or_else(|| Fault::Data(format!("memo entry {id} read before it was written")))?;
                self.stack.push(Slot::Ref(t));
            }
            _ => return Ok(false),
        }
        Ok(true)
    }

    fn text(&self, i: usize) -> Result<String, Fault> {
        match &self.arena[i] {
            Node::Value(PyObject::Str(s)) => Ok(s.clone()),
            other => Err(Fault::Data(format!("expected a str, found {other:?}"))),
        }
    }

    fn extend(&mut self, target: usize, items: Vec<usize>) -> Result<(), Fault> {
        match &mut self.arena[target] {
            Node::List(v) | Node::Set(v) => {
                v.extend(items);
                Ok(())
            }
            _ => Err(Fault::Data("APPEND to something that is not a list".into())),
        }
    }

    fn set_items(&mut self, target: usize, items: Vec<(usize, usize)>) -> Result<(), Fault> {
        match &mut self.arena[target] {
            Node::Dict(v) => {
                v.extend(items);
                Ok(())
            }
            _ => Err(Fault::Data("SETITEM on something that is not a dict".into())),
        }
    }

    /// REDUCE / NEWOBJ: the calls NumPy and the bytes encoding make are understood, others kept opaque.
    fn call(&mut self, func: usize, args: usize) -> Result<Node, Fault> {
        let Node::Global(name) = self.arena[func].clone() else {
            return Err(Fault::Data("REDUCE on something that is not a global".into()));
        };
        let argv = match &self.arena[args] {
            Node::Tuple(v) => v.clone(),
            _ => return Err(Fault::Data(format!("arguments of {name} are not a tuple"))),
        };
        let arg = |k: usize| argv.get(k).copied();
        Ok(match name.as_str() {
            "numpy.core.multiarray._reconstruct" | "numpy._core.multiarray._reconstruct" => Node::EmptyArray,
            "numpy.dtype" => Node::Dtype(arg(0).map(|i| self.text(i)).transpose()?.unwrap_or_default()),
            "_codecs.encode" => {
                // Protocol 2's bytes: encode(str, 'latin1'), each char one byte.
                let s = arg(0).map(|i| self.text(i)).transpose()?.unwrap_or_default();
                let bytes = s
                    .chars()
                    .map(|c| {
                        u8::try_from(u32::from(c)).map_err(|_| Fault::Data("latin1 bytes with a char above 255".into()))
                    })
                    .collect::<Result<Vec<u8>, _>>()?;
                Node::Value(PyObject::Bytes(bytes))
            }
            "numpy.core.numeric._frombuffer" | "numpy._core.numeric._frombuffer" => {
                // Protocol 5: _frombuffer(buffer, dtype, shape, order).
                let (Some(b), Some(d), Some(s), Some(o)) = (arg(0), arg(1), arg(2), arg(3)) else {
                    return Err(Fault::Data("_frombuffer needs 4 arguments".into()));
                };
                let order = self.text(o)?;
                Node::Value(PyObject::Array(self.array(d, s, order == "F", b)?))
            }
            _ => Node::Object { class: name, args, state: None },
        })
    }

    /// BUILD: the state of an array or a dtype completes it; other objects keep it.
    fn build(&mut self, obj: usize, state: usize) -> Result<(), Fault> {
        let fields = match &self.arena[state] {
            Node::Tuple(v) => v.clone(),
            _ => Vec::new(),
        };
        match self.arena[obj].clone() {
            Node::EmptyArray => {
                // (version, shape, dtype, is_fortran, raw bytes)
                let [_, shape, dtype, fortran, raw] = fields[..] else {
                    return Err(Fault::Data(format!("NumPy array state has {} fields, expected 5", fields.len())));
                };
                let fortran =
                    matches!(self.arena[fortran], Node::Value(PyObject::Bool(true)) | Node::Value(PyObject::Int(1)));
                let array = self.array(dtype, shape, fortran, raw)?;
                self.arena[obj] = Node::Value(PyObject::Array(array));
            }
            Node::Dtype(descr) => {
                // (version, byte order, ...): the order character goes in front of the type code.
                let order = fields.get(1).map(|&i| self.text(i)).transpose()?.unwrap_or_default();
                let code = descr.trim_start_matches(['<', '>', '|', '=']);
                self.arena[obj] = Node::Dtype(format!("{order}{code}"));
            }
            Node::Object { class, args, .. } => self.arena[obj] = Node::Object { class, args, state: Some(state) },
            _ => return Err(Fault::Data("BUILD on a plain value".into())),
        }
        Ok(())
    }

    fn array(&self, dtype: usize, shape: usize, fortran: bool, raw: usize) -> Result<NpyArray, Fault> {
        let Node::Dtype(descr) = &self.arena[dtype] else {
            return Err(Fault::Data("NumPy array without a dtype".into()));
        };
        let shape: Vec<usize> = match &self.arena[shape] {
            Node::Tuple(v) => v
                .iter()
                .map(|&i| match self.arena[i] {
                    Node::Value(PyObject::Int(n)) if n >= 0 => Ok(n as usize),
                    _ => Err(Fault::Data("NumPy shape entry is not a non-negative int".into())),
                })
                .collect::<Result<_, _>>()?,
            _ => return Err(Fault::Data("NumPy shape is not a tuple".into())),
        };
        let Node::Value(PyObject::Bytes(bytes)) = &self.arena[raw] else {
            return Err(Fault::Data("NumPy array data is not bytes (object arrays are not read)".into()));
        };
        decode_raw(descr, &shape, fortran, bytes)
    }

    /// Turns arena node `i` into an owned value (shared nodes are copied; depth-limited against cycles).
    fn resolve(&self, i: usize, depth: usize) -> Result<PyObject, Fault> {
        if depth > 64 {
            return Err(Fault::Unsupported("pickle nested deeper than 64 levels (or self-referencing)".into()));
        }
        let cost = 1 + match &self.arena[i] {
            Node::Value(PyObject::Array(a)) => a.len() / 16,
            _ => 0,
        };
        let left = self.budget.get().checked_sub(cost).ok_or_else(|| {
            Fault::Unsupported("pickle expands to far more values than its size (shared references)".into())
        })?;
        self.budget.set(left);
        let all = |v: &[usize]| v.iter().map(|&j| self.resolve(j, depth + 1)).collect::<Result<Vec<_>, _>>();
        Ok(match &self.arena[i] {
            Node::Value(v) => v.clone(),
            Node::List(v) => PyObject::List(all(v)?),
            Node::Tuple(v) => PyObject::Tuple(all(v)?),
            Node::Set(v) => PyObject::Set(all(v)?),
            Node::Dict(v) => PyObject::Dict(
                v.iter()
                    .map(|&(k, x)| Ok((self.resolve(k, depth + 1)?, self.resolve(x, depth + 1)?)))
                    .collect::<Result<_, Fault>>()?,
            ),
            Node::Global(name) => PyObject::Global(name.clone()),
            Node::Dtype(d) => PyObject::Object {
                class: "numpy.dtype".into(),
                args: Box::new(PyObject::Str(d.clone())),
                state: Box::new(PyObject::None),
            },
            Node::EmptyArray => return Err(Fault::Data("NumPy array without its state".into())),
            Node::Object { class, args, state } => PyObject::Object {
                class: class.clone(),
                args: Box::new(self.resolve(*args, depth + 1)?),
                state: Box::new(match state {
                    Some(s) => self.resolve(*s, depth + 1)?,
                    None => PyObject::None,
                }),
            },
        })
    }
}

fn pairs_of(items: &[usize]) -> Result<Vec<(usize, usize)>, Fault> {
    if !items.len().is_multiple_of(2) {
        return Err(Fault::Data("odd number of items for a dict".into()));
    }
    Ok(items.chunks_exact(2).map(|c| (c[0], c[1])).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::NpyData;

    fn fixture(name: &str) -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("testdata/pickle").join(name)
    }

    /// The same dict written with protocols 2 (bytes via `_codecs.encode`), 4 (`_reconstruct`, frames,
    /// memoised dtype) and 5 (`_frombuffer`, in-band buffers) decodes to the same value.
    #[test]
    fn reads_numpy_arrays_in_protocols_2_4_and_5() {
        let p2 = read_pickle(fixture("info_p2.pkl")).expect("protocol 2");
        for proto in [4, 5] {
            assert_eq!(read_pickle(fixture(&format!("info_p{proto}.pkl"))).expect("decodes"), p2, "protocol {proto}");
        }
        let Some(PyObject::List(src)) = p2.get("src") else { panic!("src: {p2:?}") };
        assert_eq!(src[1], PyObject::Str("train/scene-a/cloud_bin_2.pth".into()));
        // The second tgt is a memo reference to the first string.
        assert_eq!(
            p2.get("tgt"),
            Some(&PyObject::List(vec![PyObject::Str("train/scene-a/cloud_bin_0.pth".into()); 2]))
        );
        let Some(PyObject::Array(rot)) = p2.get("rot") else { panic!("rot") };
        assert_eq!(rot.shape, vec![2, 3, 3]);
        assert_eq!(rot.as_f64_vec()[..9], [0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
        let Some(PyObject::Array(overlap)) = p2.get("overlap") else { panic!("overlap") };
        assert_eq!(overlap.data, NpyData::F64(vec![0.75, 0.3125]));
    }

    /// burn's own pickle reader (`pytorch-reader`, which `burn::store::PytorchStore` loads the official
    /// `.pth` checkpoints with, in `cofinet-network`) decodes the containers of these files but not the NumPy
    /// arrays in them: the pair lists' poses and overlaps and the fragments' points, which are what this
    /// reader is for. When burn's reader decodes them, this test fails and this reader can go.
    #[test]
    fn burns_reader_leaves_the_numpy_arrays_this_one_reads() {
        use pytorch_reader::{PickleValue, PytorchReader};
        let list = PytorchReader::read_pickle_data(fixture("info_p4.pkl"), None);
        match &list {
            Ok(PickleValue::Dict(d)) => {
                assert!(matches!(d.get("src"), Some(PickleValue::List(_))), "{list:?}");
                assert!(matches!(d.get("rot"), Some(PickleValue::Unsupported(_))), "{list:?}");
            }
            other => assert!(other.is_err(), "{other:?}"),
        }
        let cloud = PytorchReader::read_pickle_data(fixture("cloud_bin_0.pth"), None);
        assert!(matches!(cloud, Err(_) | Ok(PickleValue::Unsupported(_))), "{cloud:?}");
        let Ok(PyObject::Dict(d)) = read_pickle(fixture("info_p4.pkl")) else { panic!("ours: not a dict") };
        assert!(d.iter().any(|(k, v)| *k == PyObject::Str("rot".into()) && matches!(v, PyObject::Array(_))));
        assert!(matches!(read_torch_pickle(fixture("cloud_bin_0.pth")), Ok(PyObject::Array(_))));
    }

    #[test]
    fn reads_a_numpy_array_saved_by_torch_save() {
        let PyObject::Array(a) = read_torch_pickle(fixture("cloud_bin_0.pth")).expect("pth") else {
            panic!("not an array")
        };
        assert_eq!(a.shape, vec![4, 3]);
        assert_eq!(a.to_points().expect("(N, 3)")[3], [0.0, 0.0, 1.5]);
    }

    #[test]
    fn plain_values_and_refusals() {
        // (1, -2, 3.5, 'x', b'\x00', True, None, [300, 70000, -5]) as protocol 4 bytes written by hand.
        let mut b = vec![0x80, 4, b'(', b'K', 1, b'J'];
        b.extend((-2i32).to_le_bytes());
        b.push(b'G');
        b.extend(3.5f64.to_be_bytes());
        b.extend([0x8c, 1, b'x', b'C', 1, 0, 0x88, b'N', b']', b'(', b'M']);
        b.extend(300u16.to_le_bytes());
        b.extend([0x8a, 3, 0x70, 0x11, 0x01, 0x8a, 1, 0xfb, b'e', b't', b'.']);
        let want = PyObject::Tuple(vec![
            PyObject::Int(1),
            PyObject::Int(-2),
            PyObject::Float(3.5),
            PyObject::Str("x".into()),
            PyObject::Bytes(vec![0]),
            PyObject::Bool(true),
            PyObject::None,
            PyObject::List(vec![PyObject::Int(300), PyObject::Int(70000), PyObject::Int(-5)]),
        ]);
        assert_eq!(decode_pickle(&b, Path::new("t.pkl")).expect("decodes"), want);
        // Truncated, persistent ids (torch tensors), unknown opcodes: errors that say so, never a panic.
        let err = |bytes: &[u8]| decode_pickle(bytes, Path::new("t.pkl")).expect_err("refused").to_string();
        assert!(err(&b[..20]).contains("ends inside"), "{}", err(&b[..20]));
        assert!(err(&[0x80, 2, b'K', 1, b'Q', b'.']).contains("persistent ids"));
        assert!(err(&[0x80, 2, 0xff]).contains("opcode 0xff"));
        assert!(err(&[0x80, 2, b'e', b'.']).contains("mark"));
        for cut in 0..b.len() {
            let _ = decode_pickle(&b[..cut], Path::new("t.pkl"));
        }
    }

    /// A list holding the previous list twice, 40 times over: 2^40 values from 200 bytes. Refused quickly.
    #[test]
    fn exponential_sharing_is_refused() {
        let mut b = vec![0x80, 4, b']', 0x94];
        for i in 0..40u8 {
            // [memo[i], memo[i]] memoised as i + 1.
            b.extend([b']', b'(', b'h', i, b'h', i, b'e', 0x94]);
        }
        b.push(b'.');
        let e = decode_pickle(&b, Path::new("bomb.pkl")).expect_err("refused").to_string();
        assert!(e.contains("far more values") || e.contains("deeper than 64"), "{e}");
    }
}
