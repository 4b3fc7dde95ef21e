//! A minimal Python pickle reader (protocol 2, the subset `torch.save` writes). It builds a tree
//! of [`Value`]s and never executes anything: globals stay names, calls stay (callable, args).

use std::fmt;

#[derive(Clone, PartialEq)]
pub enum Value {
    None,
    Bool(bool),
    Int(i64),
    /// An integer too large for i64, as little-endian two's complement bytes.
    BigInt(Vec<u8>),
    Float(f64),
    Str(String),
    Bytes(Vec<u8>),
    Tuple(Vec<Value>),
    List(Vec<Value>),
    Dict(Vec<(Value, Value)>),
    Global(String, String),
    /// `callable(*args)` (REDUCE / NEWOBJ), not evaluated.
    Call(Box<Value>, Box<Value>),
    /// `obj.__setstate__(state)` (BUILD), not evaluated.
    Build(Box<Value>, Box<Value>),
    /// A persistent id (torch's storages).
    Persistent(Box<Value>),
}

impl fmt::Debug for Value {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Value::None => write!(f, "None"),
            Value::Bool(b) => write!(f, "{b}"),
            Value::Int(i) => write!(f, "{i}"),
            Value::BigInt(b) => write!(f, "bigint{b:?}"),
            Value::Float(x) => write!(f, "{x}"),
            Value::Str(s) => write!(f, "{s:?}"),
            Value::Bytes(b) => write!(f, "bytes[{}]", b.len()),
            Value::Tuple(v) => f.debug_tuple("").field(v).finish(),
            Value::List(v) => f.debug_list().entries(v).finish(),
            Value::Dict(v) => f.debug_map().entries(v.iter().map(|(k, v)| (k, v))).finish(),
            Value::Global(m, n) => write!(f, "{m}.{n}"),
            Value::Call(c, a) => write!(f, "{c:?}{a:?}"),
            Value::Build(o, s) => write!(f, "build({o:?}, {s:?})"),
            Value::Persistent(p) => write!(f, "persistent({p:?})"),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum PickleError {
    #[error("pickle ends early at byte {0}")]
    Eof(usize),
    #[error("unsupported pickle opcode {0:#04x} at byte {1}")]
    Opcode(u8, usize),
    #[error("malformed pickle at byte {0}: {1}")]
    Malformed(usize, &'static str),
}

struct Machine<'a> {
    buf: &'a [u8],
    pos: usize,
    stack: Vec<Value>,
    marks: Vec<usize>,
    memo: std::collections::HashMap<u32, Value>,
}

impl<'a> Machine<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], PickleError> {
        let s = self.buf.get(self.pos..self.pos + n).ok_or(PickleError::Eof(self.pos))?;
        self.pos += n;
        Ok(s)
    }
    fn u8(&mut self) -> Result<u8, PickleError> {
        Ok(self.take(1)?[0])
    }
    fn u32(&mut self) -> Result<u32, PickleError> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().unwrap()))
    }
    fn line(&mut self) -> Result<String, PickleError> {
        let start = self.pos;
        let end = self.buf[start..].iter().position(|&b| b == b'\n').ok_or(PickleError::Eof(start))? + start;
        self.pos = end + 1;
        Ok(String::from_utf8_lossy(&self.buf[start..end]).into_owned())
    }
    fn pop(&mut self) -> Result<Value, PickleError> {
        self.stack.pop().ok_or(PickleError::Malformed(self.pos, "stack underflow"))
    }
    fn pop_mark(&mut self) -> Result<Vec<Value>, PickleError> {
        let m = self.marks.pop().ok_or(PickleError::Malformed(self.pos, "no mark"))?;
        if m > self.stack.len() {
            return Err(PickleError::Malformed(self.pos, "mark above stack"));
        }
        Ok(self.stack.split_off(m))
    }
    fn top(&mut self) -> Result<&mut Value, PickleError> {
        let p = self.pos;
        self.stack.last_mut().ok_or(PickleError::Malformed(p, "empty stack"))
    }
}

/// Reads one pickle from `buf`; returns it and the number of bytes it used.
pub fn load(buf: &[u8]) -> Result<(Value, usize), PickleError> {
    let mut m = Machine { buf, pos: 0, stack: Vec::new(), marks: Vec::new(), memo: Default::default() };
    loop {
        let at = m.pos;
        let op = m.u8()?;
        match op {
            0x80 => {
                m.u8()?; // PROTO n
            }
            b'.' => {
                let v = m.pop()?;
                return Ok((v, m.pos));
            }
            b'N' => m.stack.push(Value::None),
            0x88 => m.stack.push(Value::Bool(true)),
            0x89 => m.stack.push(Value::Bool(false)),
            b'K' => {
                let v = m.u8()?;
                m.stack.push(Value::Int(v as i64))
            }
            b'M' => {
                let v = u16::from_le_bytes(m.take(2)?.try_into().unwrap());
                m.stack.push(Value::Int(v as i64))
            }
            b'J' => {
                let v = i32::from_le_bytes(m.take(4)?.try_into().unwrap());
                m.stack.push(Value::Int(v as i64))
            }
            0x8a => {
                let n = m.u8()? as usize;
                let b = m.take(n)?.to_vec();
                m.stack.push(if n <= 8 {
                    let mut full = [if b.last().is_some_and(|&x| x & 0x80 != 0) { 0xff } else { 0 }; 8];
                    full[..n].copy_from_slice(&b);
                    Value::Int(i64::from_le_bytes(full))
                } else {
                    Value::BigInt(b)
                });
            }
            b'G' => {
                let v = f64::from_be_bytes(m.take(8)?.try_into().unwrap());
                m.stack.push(Value::Float(v))
            }
            b'X' => {
                let n = m.u32()? as usize;
                let s = String::from_utf8_lossy(m.take(n)?).into_owned();
                m.stack.push(Value::Str(s))
            }
            b'U' => {
                let n = m.u8()? as usize;
                let s = m.take(n)?.to_vec();
                m.stack.push(Value::Bytes(s))
            }
            b'T' => {
                let n = m.u32()? as usize;
                let s = m.take(n)?.to_vec();
                m.stack.push(Value::Bytes(s))
            }
            b'c' => {
                let (module, name) = (m.line()?, m.line()?);
                m.stack.push(Value::Global(module, name))
            }
            b'q' => {
                let k = m.u8()? as u32;
                let v = m.top()?.clone();
                m.memo.insert(k, v);
            }
            b'r' => {
                let k = m.u32()?;
                let v = m.top()?.clone();
                m.memo.insert(k, v);
            }
            b'h' | b'j' => {
                let k = if op == b'h' { m.u8()? as u32 } else { m.u32()? };
                let v = m.memo.get(&k).cloned().ok_or(PickleError::Malformed(at, "memo miss"))?;
                m.stack.push(v)
            }
            b'(' => m.marks.push(m.stack.len()),
            b'}' => m.stack.push(Value::Dict(Vec::new())),
            b']' => m.stack.push(Value::List(Vec::new())),
            b')' => m.stack.push(Value::Tuple(Vec::new())),
            b't' => {
                let items = m.pop_mark()?;
                m.stack.push(Value::Tuple(items))
            }
            0x85..=0x87 => {
                let n = (op - 0x84) as usize;
                if m.stack.len() < n {
                    return Err(PickleError::Malformed(at, "tuple underflow"));
                }
                let items = m.stack.split_off(m.stack.len() - n);
                m.stack.push(Value::Tuple(items))
            }
            b'Q' => {
                let pid = m.pop()?;
                m.stack.push(Value::Persistent(Box::new(pid)))
            }
            b'R' | 0x81 => {
                let args = m.pop()?;
                let callable = m.pop()?;
                m.stack.push(Value::Call(Box::new(callable), Box::new(args)))
            }
            b'b' => {
                let state = m.pop()?;
                let obj = m.pop()?;
                m.stack.push(Value::Build(Box::new(obj), Box::new(state)))
            }
            b's' | b'u' => {
                let items = if op == b'u' {
                    m.pop_mark()?
                } else {
                    let v = m.pop()?;
                    let k = m.pop()?;
                    vec![k, v]
                };
                if items.len() % 2 != 0 {
                    return Err(PickleError::Malformed(at, "odd SETITEMS"));
                }
                let mut pairs = Vec::new();
                let mut it = items.into_iter();
                while let (Some(k), Some(v)) = (it.next(), it.next()) {
                    pairs.push((k, v));
                }
                // Items go into a dict, or into the dict an OrderedDict() call will become.
                match m.top()? {
                    Value::Dict(d) => d.extend(pairs),
                    call @ Value::Call(..) => {
                        let c = std::mem::replace(call, Value::None);
                        *call = Value::Build(Box::new(c), Box::new(Value::Dict(pairs)));
                    }
                    Value::Build(_, state) => match state.as_mut() {
                        Value::Dict(d) => d.extend(pairs),
                        _ => return Err(PickleError::Malformed(at, "SETITEMS on a non-dict")),
                    },
                    _ => return Err(PickleError::Malformed(at, "SETITEMS on a non-dict")),
                }
            }
            b'a' | b'e' => {
                let items = if op == b'e' { m.pop_mark()? } else { vec![m.pop()?] };
                match m.top()? {
                    Value::List(l) => l.extend(items),
                    _ => return Err(PickleError::Malformed(at, "APPENDS on a non-list")),
                }
            }
            other => return Err(PickleError::Opcode(other, at)),
        }
    }
}
