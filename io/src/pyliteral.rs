//! A parser for the Python literal subset found in `.npy` headers:
//! dicts, tuples, lists, strings, integers, `True`, `False` and `None`.

/// A parsed Python literal.
#[derive(Clone, Debug, PartialEq)]
pub(super) enum PyValue {
    /// A quoted string.
    Str(String),
    /// `True` or `False`.
    Bool(bool),
    /// `None`.
    None,
    /// An integer.
    Int(i64),
    /// `( ... )`.
    Tuple(Vec<PyValue>),
    /// `[ ... ]`.
    List(Vec<PyValue>),
    /// `{ key: value, ... }` in source order.
    Dict(Vec<(PyValue, PyValue)>),
}

impl PyValue {
    /// Looks up a string key in a dict; `None` for missing keys and non-dicts.
    pub(super) fn get(&self, key: &str) -> Option<&PyValue> {
        match self {
            PyValue::Dict(entries) => {
                entries.iter().find(|(k, _)| matches!(k, PyValue::Str(s) if s == key)).map(|(_, v)| v)
            }
            _ => None,
        }
    }
}

/// Deepest nesting accepted, so hostile headers cannot exhaust the stack.
const MAX_DEPTH: usize = 32;

/// Recursive-descent parser state.
struct Parser<'a> {
    text: &'a [u8],
    pos: usize,
}

impl Parser<'_> {
    /// The next non-whitespace byte, without consuming it.
    fn peek(&mut self) -> Option<u8> {
        while self.text.get(self.pos).is_some_and(u8::is_ascii_whitespace) {
            self.pos += 1;
        }
        self.text.get(self.pos).copied()
    }

    /// An error message pointing at the current position.
    fn error(&self, what: &str) -> String {
        format!("{what} at character {}", self.pos)
    }

    /// Parses one value.
    fn value(&mut self, depth: usize) -> Result<PyValue, String> {
        if depth > MAX_DEPTH {
            return Err(self.error("nesting too deep"));
        }
        match self.peek() {
            Some(b'{') => self.dict(depth),
            Some(b'(') => self.sequence(b')', depth).map(PyValue::Tuple),
            Some(b'[') => self.sequence(b']', depth).map(PyValue::List),
            Some(q @ (b'\'' | b'"')) => self.string(q),
            Some(c) if c == b'-' || c.is_ascii_digit() => self.int(),
            Some(c) if c.is_ascii_alphabetic() => self.word(),
            Some(_) => Err(self.error("unexpected character")),
            None => Err(self.error("unexpected end")),
        }
    }

    /// Parses `open items... close` with optional trailing comma; `pos` is at `open`.
    fn sequence(&mut self, close: u8, depth: usize) -> Result<Vec<PyValue>, String> {
        self.pos += 1;
        let mut items = Vec::new();
        loop {
            if self.peek() == Some(close) {
                self.pos += 1;
                return Ok(items);
            }
            items.push(self.value(depth + 1)?);
            match self.peek() {
                Some(b',') => self.pos += 1,
                Some(c) if c == close => {}
                _ => return Err(self.error("expected ',' or closing bracket")),
            }
        }
    }

    /// Parses `{ key: value, ... }`; `pos` is at `{`.
    fn dict(&mut self, depth: usize) -> Result<PyValue, String> {
        self.pos += 1;
        let mut entries = Vec::new();
        loop {
            if self.peek() == Some(b'}') {
                self.pos += 1;
                return Ok(PyValue::Dict(entries));
            }
            let key = self.value(depth + 1)?;
            if self.peek() != Some(b':') {
                return Err(self.error("expected ':'"));
            }
            self.pos += 1;
            entries.push((key, self.value(depth + 1)?));
            match self.peek() {
                Some(b',') => self.pos += 1,
                Some(b'}') => {}
                _ => return Err(self.error("expected ',' or '}'")),
            }
        }
    }

    /// Parses a quoted string (backslash escapes the next byte); `pos` is at the quote.
    fn string(&mut self, quote: u8) -> Result<PyValue, String> {
        self.pos += 1;
        let mut bytes = Vec::new();
        loop {
            let c = *self.text.get(self.pos).ok_or_else(|| self.error("unterminated string"))?;
            self.pos += 1;
            match c {
                _ if c == quote => {
                    return Ok(PyValue::Str(String::from_utf8_lossy(&bytes).into_owned()));
                }
                b'\\' => {
                    bytes.push(*self.text.get(self.pos).ok_or_else(|| self.error("unterminated string"))?);
                    self.pos += 1;
                }
                _ => bytes.push(c),
            }
        }
    }

    /// Parses an integer, accepting Python 2's `L` suffix.
    fn int(&mut self) -> Result<PyValue, String> {
        let start = self.pos;
        if self.text.get(self.pos) == Some(&b'-') {
            self.pos += 1;
        }
        while self.text.get(self.pos).is_some_and(u8::is_ascii_digit) {
            self.pos += 1;
        }
        let digits = std::str::from_utf8(&self.text[start..self.pos]).map_err(|_| self.error("bad integer"))?;
        let value = digits.parse().map_err(|_| self.error(&format!("bad integer {digits:?}")))?;
        if matches!(self.text.get(self.pos), Some(b'L' | b'l')) {
            self.pos += 1;
        }
        Ok(PyValue::Int(value))
    }

    /// Parses `True`, `False` or `None`.
    fn word(&mut self) -> Result<PyValue, String> {
        let start = self.pos;
        while self.text.get(self.pos).is_some_and(|c| c.is_ascii_alphanumeric() || *c == b'_') {
            self.pos += 1;
        }
        match &self.text[start..self.pos] {
            b"True" => Ok(PyValue::Bool(true)),
            b"False" => Ok(PyValue::Bool(false)),
            b"None" => Ok(PyValue::None),
            other => Err(format!("unknown name {:?} at character {start}", String::from_utf8_lossy(other))),
        }
    }
}

/// Parses a complete literal; trailing whitespace is allowed, anything else is an error.
pub(super) fn parse(text: &str) -> Result<PyValue, String> {
    let mut parser = Parser { text: text.as_bytes(), pos: 0 };
    let value = parser.value(0)?;
    match parser.peek() {
        None => Ok(value),
        Some(_) => Err(parser.error("unexpected trailing text")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_a_numpy_header() {
        let v = parse("{'descr': '<f4', 'fortran_order': False, 'shape': (3L, 4), }   \n").expect("valid");
        assert_eq!(v.get("descr"), Some(&PyValue::Str("<f4".into())));
        assert_eq!(v.get("fortran_order"), Some(&PyValue::Bool(false)));
        assert_eq!(v.get("shape"), Some(&PyValue::Tuple(vec![PyValue::Int(3), PyValue::Int(4)])));
        assert_eq!(parse("(5,)"), Ok(PyValue::Tuple(vec![PyValue::Int(5)])));
        assert_eq!(
            parse("[\"a\\\"b\", None, True, -2]").expect("list"),
            PyValue::List(vec![PyValue::Str("a\"b".into()), PyValue::None, PyValue::Bool(true), PyValue::Int(-2)])
        );
    }

    #[test]
    fn rejects_malformed_literals() {
        for bad in ["", "{", "{'a' 1}", "(1 2)", "'open", "yes", "99999999999999999999", "{} x", "@", &"(".repeat(100)]
        {
            assert!(parse(bad).is_err(), "{bad:?}");
        }
    }
}
