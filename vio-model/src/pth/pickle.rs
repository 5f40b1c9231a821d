//! A pickle machine restricted to building data: globals are names, calls to known torch
//! functions build tensor descriptions, calls to anything else build opaque values; nothing from
//! the file is ever executed.
//!
//! Work and memory are linear in the pickle. Every opcode consumes at least one byte and adds at
//! most one value to the arena; values refer to one another by index, so a memoised value used
//! again (`BINGET`) is shared, never copied. Strings are interned once, when they are read, and
//! afterwards handled by index: a global lookup, a dict key or a storage key of a large
//! memoised string costs the same as one of a short string. A call looks only at the arguments
//! it needs, and a tensor keeps its size and stride as references to their tuples (read, and
//! bounded to [`MAX_DIMS`], once per tensor of the state_dict).

use super::PthError;
use std::cell::Cell;
use std::collections::HashMap;
use std::rc::Rc;

/// Index of a value in [`Heap::objs`].
pub(super) type Id = usize;

/// Index of an interned string in [`Heap::strs`]; equal strings have equal indices.
pub(super) type Sid = usize;

/// A dict in insertion order (Python's, and so the state_dict's), with an index for the keys
/// that can be compared without Python semantics.
#[derive(Default)]
pub(super) struct Dict {
    pub(super) items: Vec<(Id, Id)>,
    index: HashMap<Key, usize>,
    /// How many of the values are tensors, kept as items are set.
    pub(super) tensors: usize,
}

#[derive(Clone, Copy, PartialEq, Eq, Hash)]
enum Key {
    Str(Sid),
    Int(i64),
}

/// What names a storage's zip entry: `data/<key>`.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub(super) enum StorageKey {
    Str(Sid),
    Int(i64),
}

/// A tensor as `_rebuild_tensor_v2` describes it, checked when it is materialised. `size` and
/// `stride` are the tuples (or lists) passed to the call.
pub(super) struct TensorSpec {
    pub(super) storage: Id,
    pub(super) offset: i64,
    pub(super) size: Id,
    pub(super) stride: Id,
}

/// A pickled value.
pub(super) enum Obj {
    None,
    Bool(bool),
    Int(i64),
    Float,
    Str(Sid),
    Bytes,
    Tuple(Vec<Id>),
    List(Vec<Id>),
    Dict(Box<Dict>),
    Set(Vec<Id>),
    Global {
        module: Sid,
        name: Sid,
    },
    Storage {
        /// The storage class, a [`Obj::Global`].
        class: Id,
        key: StorageKey,
    },
    Tensor(TensorSpec),
    /// An instance of a class this reader does not interpret (kept so the rest still loads):
    /// the class (a [`Obj::Global`]) when it is known.
    Opaque(Option<Id>),
}

impl Obj {
    pub(super) fn kind(&self) -> &'static str {
        match self {
            Obj::None => "None",
            Obj::Bool(_) => "bool",
            Obj::Int(_) => "int",
            Obj::Float => "float",
            Obj::Str(_) => "str",
            Obj::Bytes => "bytes",
            Obj::Tuple(_) => "tuple",
            Obj::List(_) => "list",
            Obj::Dict(_) => "dict",
            Obj::Set(_) => "set",
            Obj::Global { .. } => "global",
            Obj::Storage { .. } => "storage",
            Obj::Tensor(_) => "tensor",
            Obj::Opaque(_) => "object",
        }
    }
}

/// Every value a pickle built, and its strings.
#[derive(Default)]
pub(super) struct Heap {
    objs: Vec<Obj>,
    pub(super) strs: Vec<Rc<str>>,
    interned: HashMap<Rc<str>, Sid>,
    /// How many times a value was looked at: every reading of a value goes through [`Heap::get`]
    /// or [`Heap::get_mut`], so this is a measure of the reader's work that the tests hold to
    /// linear in the input (timings would be flaky).
    visits: Cell<u64>,
}

impl Heap {
    pub(super) fn get(&self, id: Id) -> &Obj {
        self.visits.set(self.visits.get() + 1);
        &self.objs[id]
    }

    fn get_mut(&mut self, id: Id) -> &mut Obj {
        *self.visits.get_mut() += 1;
        &mut self.objs[id]
    }

    fn add(&mut self, o: Obj) -> Id {
        self.objs.push(o);
        self.objs.len() - 1
    }

    /// See [`Heap::visits`].
    pub(super) fn visits(&self) -> u64 {
        self.visits.get()
    }

    /// The index of `s`, adding it if it is new.
    fn intern(&mut self, s: &str) -> Sid {
        if let Some(&sid) = self.interned.get(s) {
            return sid;
        }
        let rc: Rc<str> = Rc::from(s);
        self.strs.push(rc.clone());
        self.interned.insert(rc, self.strs.len() - 1);
        self.strs.len() - 1
    }

    /// The index of `s` if the pickle holds that string.
    pub(super) fn sid_of(&self, s: &str) -> Option<Sid> {
        self.interned.get(s).copied()
    }

    pub(super) fn str(&self, sid: Sid) -> &str {
        &self.strs[sid]
    }

    /// `module.name` of a global, for messages.
    pub(super) fn global_name(&self, id: Id) -> Option<(&str, &str)> {
        match self.get(id) {
            Obj::Global { module, name } => Some((self.str(*module), self.str(*name))),
            _ => None,
        }
    }

    /// The kind, with the class name for opaque objects.
    pub(super) fn describe(&self, id: Id) -> String {
        match self.get(id) {
            Obj::Opaque(Some(class)) => match self.global_name(*class) {
                Some((m, n)) => format!("an object of `{m}.{n}`"),
                None => "an object".to_string(),
            },
            o => format!("a {}", o.kind()),
        }
    }

    /// The dict whose values are the checkpoint's tensors: the root, or one it wraps.
    pub(super) fn find_state_dict(&self, root: Id, file: &str) -> Result<&Dict, PthError> {
        let tensors = |id: Id| match self.get(id) {
            Obj::Dict(d) if d.tensors > 0 => Some(&**d),
            _ => None,
        };
        let none = |what: String| PthError::NoStateDict {
            file: file.to_string(),
            what,
        };
        let Obj::Dict(d) = self.get(root) else {
            return Err(none(format!(
                "the checkpoint holds {}, not a dict",
                self.describe(root)
            )));
        };
        if let Some(d) = tensors(root) {
            return Ok(d);
        }
        for wanted in ["state_dict", "model_state_dict", "model", "net", "module"] {
            let Some(sid) = self.sid_of(wanted) else {
                continue;
            };
            if let Some(&slot) = d.index.get(&Key::Str(sid)) {
                if let Some(d) = tensors(d.items[slot].1) {
                    return Ok(d);
                }
            }
        }
        let mut candidates = d.items.iter().filter_map(|&(_, v)| tensors(v));
        match (candidates.next(), candidates.next()) {
            (Some(v), None) => Ok(v),
            (Some(_), Some(_)) => Err(none(
                "the top-level dict holds several dicts of tensors and none is called \
                 `state_dict`"
                    .to_string(),
            )),
            (None, _) => Err(none("no dict of tensors in the checkpoint".to_string())),
        }
    }
}

/// How deep `_rebuild_from_type_v2` may nest calls; torch uses one level.
const MAX_CALL_DEPTH: usize = 8;

/// The most dimensions a tensor may have: far above any real layer (this network's deepest is
/// 4), and it bounds what one tensor's size and stride cost to read.
pub(super) const MAX_DIMS: usize = 64;

/// The first arguments of a call (all a known callable needs) and how many there are.
struct Args {
    first: [Id; 4],
    len: usize,
}

/// The pickle machine.
pub(super) struct Vm<'a> {
    file: &'a str,
    data: &'a [u8],
    pos: usize,
    /// Position of the opcode being executed, for messages.
    op_pos: usize,
    pub(super) heap: Heap,
    stack: Vec<Id>,
    marks: Vec<usize>,
    memo: HashMap<u64, Id>,
}

type PResult<T> = Result<T, PthError>;

impl<'a> Vm<'a> {
    pub(super) fn new(data: &'a [u8], file: &'a str) -> Self {
        Vm {
            file,
            data,
            pos: 0,
            op_pos: 0,
            heap: Heap::default(),
            stack: Vec::new(),
            marks: Vec::new(),
            memo: HashMap::new(),
        }
    }

    fn err(&self, what: impl Into<String>) -> PthError {
        PthError::Pickle {
            file: self.file.to_string(),
            pos: self.op_pos,
            what: what.into(),
        }
    }

    fn obj(&self, id: Id) -> &Obj {
        self.heap.get(id)
    }

    fn take(&mut self, n: usize) -> PResult<&'a [u8]> {
        let data = self.data;
        let s = self
            .pos
            .checked_add(n)
            .and_then(|end| data.get(self.pos..end))
            .ok_or_else(|| self.err("pickle is truncated"))?;
        self.pos += n;
        Ok(s)
    }

    fn take_arr<const N: usize>(&mut self) -> PResult<[u8; N]> {
        let mut a = [0u8; N];
        a.copy_from_slice(self.take(N)?);
        Ok(a)
    }

    fn u8(&mut self) -> PResult<u8> {
        Ok(self.take_arr::<1>()?[0])
    }

    fn u16(&mut self) -> PResult<u16> {
        Ok(u16::from_le_bytes(self.take_arr()?))
    }

    fn u32(&mut self) -> PResult<u32> {
        Ok(u32::from_le_bytes(self.take_arr()?))
    }

    fn u64(&mut self) -> PResult<u64> {
        Ok(u64::from_le_bytes(self.take_arr()?))
    }

    /// A length argument, which must fit in what is left of the pickle.
    fn len_arg(&mut self, n: u64) -> PResult<usize> {
        usize::try_from(n)
            .ok()
            .filter(|&n| n <= self.data.len() - self.pos.min(self.data.len()))
            .ok_or_else(|| self.err(format!("length {n} runs past the end of the pickle")))
    }

    /// A newline-terminated UTF-8 name (the text `GLOBAL` opcode), interned.
    fn line(&mut self) -> PResult<Sid> {
        let rest = self.data.get(self.pos..).unwrap_or(&[]);
        let n = rest
            .iter()
            .position(|&c| c == b'\n')
            .ok_or_else(|| self.err("unterminated GLOBAL name"))?;
        let s =
            std::str::from_utf8(&rest[..n]).map_err(|_| self.err("GLOBAL name is not UTF-8"))?;
        self.pos += n + 1;
        Ok(self.heap.intern(s))
    }

    fn alloc(&mut self, o: Obj) -> Id {
        self.heap.add(o)
    }

    fn push(&mut self, o: Obj) {
        let id = self.alloc(o);
        self.stack.push(id);
    }

    /// The bottom of the current mark frame: pops may not go below it.
    fn floor(&self) -> usize {
        self.marks.last().copied().unwrap_or(0)
    }

    fn pop(&mut self) -> PResult<Id> {
        if self.stack.len() <= self.floor() {
            return Err(self.err("stack underflow"));
        }
        self.stack.pop().ok_or_else(|| self.err("stack underflow"))
    }

    fn peek(&self) -> PResult<Id> {
        if self.stack.len() <= self.floor() {
            return Err(self.err("stack underflow"));
        }
        self.stack
            .last()
            .copied()
            .ok_or_else(|| self.err("stack underflow"))
    }

    fn pop_mark(&mut self) -> PResult<Vec<Id>> {
        let m = self
            .marks
            .pop()
            .ok_or_else(|| self.err("no MARK on the stack"))?;
        Ok(self.stack.split_off(m.min(self.stack.len())))
    }

    fn int_of(&self, id: Id, what: &str) -> PResult<i64> {
        match self.obj(id) {
            Obj::Int(i) => Ok(*i),
            Obj::Bool(b) => Ok(*b as i64),
            o => Err(self.err(format!("{what} is a {}, expected an int", o.kind()))),
        }
    }

    /// Checks that `id` is a tuple or list (its items are read when the tensor is built).
    fn seq_of(&self, id: Id, what: &str) -> PResult<Id> {
        match self.obj(id) {
            Obj::Tuple(_) | Obj::List(_) => Ok(id),
            o => Err(self.err(format!("{what} is a {}, expected a tuple", o.kind()))),
        }
    }

    fn set_item(&mut self, dict: Id, k: Id, v: Id) -> PResult<()> {
        let key = match self.obj(k) {
            Obj::Str(s) => Some(Key::Str(*s)),
            Obj::Int(i) => Some(Key::Int(*i)),
            _ => None,
        };
        let is_tensor = |heap: &Heap, id: Id| matches!(heap.get(id), Obj::Tensor(_)) as usize;
        let new = is_tensor(&self.heap, v);
        let (slot, old) = match self.obj(dict) {
            Obj::Dict(d) => {
                let slot = key.and_then(|key| d.index.get(&key).copied());
                let old = slot.map_or(0, |s| is_tensor(&self.heap, d.items[s].1));
                (slot, old)
            }
            Obj::Opaque(_) => return Ok(()),
            o => return Err(self.err(format!("SETITEM on a {}", o.kind()))),
        };
        if let Obj::Dict(d) = self.heap.get_mut(dict) {
            d.tensors = d.tensors + new - old;
            match (slot, key) {
                (Some(slot), _) => d.items[slot].1 = v,
                (None, Some(key)) => {
                    d.index.insert(key, d.items.len());
                    d.items.push((k, v));
                }
                (None, None) => d.items.push((k, v)),
            }
        }
        Ok(())
    }

    fn extend(&mut self, list: Id, items: Vec<Id>) -> PResult<()> {
        match self.heap.get_mut(list) {
            Obj::List(l) | Obj::Set(l) => {
                l.extend(items);
                Ok(())
            }
            Obj::Opaque(_) => Ok(()),
            o => {
                let kind = o.kind();
                Err(self.err(format!("APPEND to a {kind}")))
            }
        }
    }

    /// `BINPERSID`: torch's persistent id for a storage.
    fn persistent_load(&mut self, pid: Id) -> PResult<Obj> {
        let t = match self.obj(pid) {
            Obj::Tuple(t) if t.len() >= 5 => [t[0], t[1], t[2]],
            Obj::Tuple(_) => {
                return Err(self.err("persistent id is not ('storage', type, key, location, numel)"))
            }
            o => return Err(self.err(format!("persistent id is a {}, expected a tuple", o.kind()))),
        };
        if !matches!(self.obj(t[0]), Obj::Str(s) if self.heap.str(*s) == "storage") {
            return Err(self.err("persistent id is not ('storage', type, key, location, numel)"));
        }
        let class = match self.obj(t[1]) {
            Obj::Global { .. } => t[1],
            o => return Err(self.err(format!("storage type is a {}, expected a class", o.kind()))),
        };
        let key = match self.obj(t[2]) {
            Obj::Str(s) => StorageKey::Str(*s),
            Obj::Int(i) => StorageKey::Int(*i),
            o => return Err(self.err(format!("storage key is a {}, expected a str", o.kind()))),
        };
        Ok(Obj::Storage { class, key })
    }

    fn args_of(&self, args: Id, func: Id) -> PResult<Args> {
        match self.obj(args) {
            Obj::Tuple(v) => {
                let mut first = [0; 4];
                let len = v.len().min(4);
                first[..len].copy_from_slice(&v[..len]);
                Ok(Args { first, len })
            }
            o => {
                let (m, n) = self.heap.global_name(func).unwrap_or(("?", "?"));
                Err(self.err(format!(
                    "arguments of {m}.{n} are a {}, not a tuple",
                    o.kind()
                )))
            }
        }
    }

    /// `REDUCE`: the calls torch.save emits; any other callable yields an opaque object.
    fn call(&mut self, func: Id, args: Id, depth: usize) -> PResult<Id> {
        let Some((module, name)) = self.heap.global_name(func) else {
            return Ok(self.alloc(Obj::Opaque(None)));
        };
        #[derive(PartialEq)]
        enum Known {
            Dict,
            Tensor,
            Parameter,
            FromType,
            Other,
        }
        let known = match (module, name) {
            ("collections", "OrderedDict") | ("builtins", "dict") => Known::Dict,
            ("torch._utils", "_rebuild_tensor_v2") | ("torch._utils", "_rebuild_tensor") => {
                Known::Tensor
            }
            // nn.Parameter pickles as its data plus flags that do not matter here.
            ("torch._utils", "_rebuild_parameter")
            | ("torch._utils", "_rebuild_parameter_with_state") => Known::Parameter,
            // Tensor subclasses: `(func, new_type, args, state)`; the data is `func(*args)`.
            ("torch._tensor", "_rebuild_from_type_v2")
            | ("torch._tensor", "_rebuild_from_type") => Known::FromType,
            _ => Known::Other,
        };
        if known == Known::Other {
            return Ok(self.alloc(Obj::Opaque(Some(func))));
        }
        let a = self.args_of(args, func)?;
        let arg = |i: usize| {
            if i < a.len {
                Ok(a.first[i])
            } else {
                let (m, n) = self.heap.global_name(func).unwrap_or(("?", "?"));
                Err(self.err(format!("{m}.{n} needs at least {} arguments", i + 1)))
            }
        };
        match known {
            Known::Dict if a.len == 0 => Ok(self.alloc(Obj::Dict(Box::default()))),
            Known::Dict | Known::Other => Ok(self.alloc(Obj::Opaque(Some(func)))),
            Known::Tensor => {
                let storage = arg(0)?;
                if !matches!(self.obj(storage), Obj::Storage { .. }) {
                    let name = self.heap.global_name(func).map_or("", |g| g.1);
                    return Err(self.err(format!(
                        "{name}: storage argument is a {}",
                        self.obj(storage).kind()
                    )));
                }
                let offset = self.int_of(arg(1)?, "storage_offset")?;
                let size = self.seq_of(arg(2)?, "size")?;
                let stride = self.seq_of(arg(3)?, "stride")?;
                Ok(self.alloc(Obj::Tensor(TensorSpec {
                    storage,
                    offset,
                    size,
                    stride,
                })))
            }
            Known::Parameter => arg(0),
            Known::FromType => {
                if depth >= MAX_CALL_DEPTH {
                    let name = self.heap.global_name(func).map_or("", |g| g.1);
                    return Err(self.err(format!("{name} nested too deeply")));
                }
                let (f, a) = (arg(0)?, arg(2)?);
                self.call(f, a, depth + 1)
            }
        }
    }

    /// A string of `n` bytes as a value: interned when it is UTF-8, else opaque bytes.
    fn push_str(&mut self, n: usize, what: &str) -> PResult<()> {
        let b = self.take(n)?;
        let o = match std::str::from_utf8(b) {
            Ok(s) => Obj::Str(self.heap.intern(s)),
            Err(_) if what == "bytes" => Obj::Bytes,
            Err(_) => return Err(self.err(format!("{what} is not valid UTF-8"))),
        };
        self.push(o);
        Ok(())
    }

    /// Runs the pickle to its STOP and returns the value it leaves.
    pub(super) fn run(&mut self) -> PResult<Id> {
        loop {
            self.op_pos = self.pos;
            let op = self.u8()?;
            match op {
                0x80 => {
                    // PROTO
                    let v = self.u8()?;
                    if v > 5 {
                        return Err(self.err(format!("pickle protocol {v} is not supported")));
                    }
                }
                0x95 => {
                    // FRAME: framing is transparent to a reader holding the whole pickle.
                    self.u64()?;
                }
                b'.' => return self.pop(),                 // STOP
                b'(' => self.marks.push(self.stack.len()), // MARK
                b'0' => {
                    // POP (of a MARK, too)
                    if self.stack.len() == self.floor() && !self.marks.is_empty() {
                        self.marks.pop();
                    } else {
                        self.pop()?;
                    }
                }
                b'1' => {
                    self.pop_mark()?; // POP_MARK
                }
                b'2' => {
                    let top = self.peek()?; // DUP
                    self.stack.push(top);
                }
                b'N' => self.push(Obj::None),
                0x88 => self.push(Obj::Bool(true)),
                0x89 => self.push(Obj::Bool(false)),
                b'J' => {
                    let v = i32::from_le_bytes(self.take_arr()?);
                    self.push(Obj::Int(v as i64));
                }
                b'K' => {
                    let v = self.u8()?;
                    self.push(Obj::Int(v as i64));
                }
                b'M' => {
                    let v = self.u16()?;
                    self.push(Obj::Int(v as i64));
                }
                0x8a | 0x8b => {
                    // LONG1, LONG4: little-endian two's complement of n bytes.
                    let n = if op == 0x8a {
                        self.u8()? as u64
                    } else {
                        let n = i32::from_le_bytes(self.take_arr()?);
                        u64::try_from(n).map_err(|_| self.err("negative LONG4 length"))?
                    };
                    let n = self.len_arg(n)?;
                    let b = self.take(n)?;
                    let neg = b.last().is_some_and(|&x| x & 0x80 != 0);
                    let fill = if neg { 0xff } else { 0 };
                    if b.iter().skip(8).any(|&x| x != fill) {
                        return Err(self.err("integer does not fit in 64 bits"));
                    }
                    let mut a = [fill; 8];
                    for (d, s) in a.iter_mut().zip(b) {
                        *d = *s;
                    }
                    let v = i64::from_le_bytes(a);
                    if n > 8 && (v < 0) != neg {
                        return Err(self.err("integer does not fit in 64 bits"));
                    }
                    self.push(Obj::Int(v));
                }
                b'G' => {
                    self.take(8)?; // BINFLOAT: no float matters to a state_dict's tensors
                    self.push(Obj::Float);
                }
                b'X' | 0x8c | 0x8d => {
                    // BINUNICODE, SHORT_BINUNICODE, BINUNICODE8
                    let n = match op {
                        b'X' => self.u32()? as u64,
                        0x8c => self.u8()? as u64,
                        _ => self.u64()?,
                    };
                    let n = self.len_arg(n)?;
                    self.push_str(n, "string")?;
                }
                b'T' | b'U' => {
                    // BINSTRING, SHORT_BINSTRING: Python 2 str, decoded as UTF-8 like torch.load.
                    let n = if op == b'T' {
                        let n = i32::from_le_bytes(self.take_arr()?);
                        u64::try_from(n).map_err(|_| self.err("negative BINSTRING length"))?
                    } else {
                        self.u8()? as u64
                    };
                    let n = self.len_arg(n)?;
                    self.push_str(n, "bytes")?;
                }
                b'B' | b'C' | 0x8e => {
                    // BINBYTES, SHORT_BINBYTES, BINBYTES8
                    let n = match op {
                        b'B' => self.u32()? as u64,
                        b'C' => self.u8()? as u64,
                        _ => self.u64()?,
                    };
                    let n = self.len_arg(n)?;
                    self.take(n)?;
                    self.push(Obj::Bytes);
                }
                b')' => self.push(Obj::Tuple(Vec::new())),
                b't' => {
                    let items = self.pop_mark()?;
                    self.push(Obj::Tuple(items));
                }
                0x85..=0x87 => {
                    // TUPLE1..3
                    let n = (op - 0x84) as usize;
                    let mut items = vec![0; n];
                    for slot in items.iter_mut().rev() {
                        *slot = self.pop()?;
                    }
                    self.push(Obj::Tuple(items));
                }
                b']' => self.push(Obj::List(Vec::new())),
                b'l' => {
                    let items = self.pop_mark()?;
                    self.push(Obj::List(items));
                }
                b'a' => {
                    let v = self.pop()?;
                    let list = self.peek()?;
                    self.extend(list, vec![v])?;
                }
                b'e' => {
                    let items = self.pop_mark()?;
                    let list = self.peek()?;
                    self.extend(list, items)?;
                }
                b'}' => self.push(Obj::Dict(Box::default())),
                b'd' | b'u' => {
                    // DICT, SETITEMS
                    let items = self.pop_mark()?;
                    if items.len() % 2 != 0 {
                        return Err(self.err("odd number of items for a dict"));
                    }
                    let dict = if op == b'd' {
                        let id = self.alloc(Obj::Dict(Box::default()));
                        self.stack.push(id);
                        id
                    } else {
                        self.peek()?
                    };
                    for kv in items.chunks_exact(2) {
                        self.set_item(dict, kv[0], kv[1])?;
                    }
                }
                b's' => {
                    let v = self.pop()?;
                    let k = self.pop()?;
                    let dict = self.peek()?;
                    self.set_item(dict, k, v)?;
                }
                0x8f => self.push(Obj::Set(Vec::new())), // EMPTY_SET
                0x90 => {
                    let items = self.pop_mark()?; // ADDITEMS
                    let set = self.peek()?;
                    self.extend(set, items)?;
                }
                0x91 => {
                    let items = self.pop_mark()?; // FROZENSET
                    self.push(Obj::Set(items));
                }
                b'c' => {
                    let module = self.line()?;
                    let name = self.line()?;
                    self.push(Obj::Global { module, name });
                }
                0x93 => {
                    // STACK_GLOBAL
                    let name = self.pop()?;
                    let module = self.pop()?;
                    let (&Obj::Str(module), &Obj::Str(name)) = (self.obj(module), self.obj(name))
                    else {
                        return Err(self.err("STACK_GLOBAL needs two strings"));
                    };
                    self.push(Obj::Global { module, name });
                }
                b'Q' => {
                    let pid = self.pop()?;
                    let o = self.persistent_load(pid)?;
                    self.push(o);
                }
                b'R' => {
                    let args = self.pop()?;
                    let func = self.pop()?;
                    let id = self.call(func, args, 0)?;
                    self.stack.push(id);
                }
                0x81 | 0x92 => {
                    // NEWOBJ, NEWOBJ_EX: an instance of a class; its contents do not matter.
                    if op == 0x92 {
                        self.pop()?;
                    }
                    self.pop()?;
                    let cls = self.pop()?;
                    let class = matches!(self.obj(cls), Obj::Global { .. }).then_some(cls);
                    self.push(Obj::Opaque(class));
                }
                b'b' => {
                    // BUILD: sets attributes (an OrderedDict's `_metadata`), which we ignore.
                    self.pop()?;
                    self.peek()?;
                }
                b'q' | b'r' | 0x94 => {
                    // BINPUT, LONG_BINPUT, MEMOIZE
                    let key = match op {
                        b'q' => self.u8()? as u64,
                        b'r' => self.u32()? as u64,
                        _ => self.memo.len() as u64,
                    };
                    let top = self.peek()?;
                    self.memo.insert(key, top);
                }
                b'h' | b'j' => {
                    // BINGET, LONG_BINGET
                    let key = if op == b'h' {
                        self.u8()? as u64
                    } else {
                        self.u32()? as u64
                    };
                    let id = *self
                        .memo
                        .get(&key)
                        .ok_or_else(|| self.err(format!("memo key {key} is not set")))?;
                    self.stack.push(id);
                }
                _ => {
                    return Err(PthError::UnsupportedOpcode {
                        file: self.file.to_string(),
                        pos: self.op_pos,
                        opcode: op,
                    })
                }
            }
        }
    }
}
