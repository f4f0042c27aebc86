//! Flatten a params or state struct into 32-bit words, in declaration order, for the GPU:
//! `f32` as its bits, `u32` and `i32` as is, `bool` as 0/1, a unit enum variant as its index, arrays
//! element by element. Each word is recorded with its field name and kind, so that the
//! layout test can hold the WGSL struct (read through naga) against the Rust one.

use serde::ser::{self, Impossible, Serialize};
use std::fmt;

/// What a word holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WordKind {
    F32,
    U32,
    I32,
}

/// One word with the (dotted, for nested arrays: `obs_x.2`) name of its field.
#[derive(Clone, Debug, PartialEq)]
pub struct Word {
    pub name: String,
    pub kind: WordKind,
    pub bits: u32,
}

#[derive(Debug)]
pub struct WordsError(String);
impl fmt::Display for WordsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for WordsError {}
impl ser::Error for WordsError {
    fn custom<T: fmt::Display>(msg: T) -> Self {
        WordsError(msg.to_string())
    }
}

/// The words of `value` (a struct of 32-bit scalars, bools, unit enums and arrays of them).
pub fn to_words<T: Serialize>(value: &T) -> Result<Vec<Word>, WordsError> {
    let mut s = Words { out: Vec::new(), path: Vec::new() };
    value.serialize(&mut s)?;
    Ok(s.out)
}

struct Words {
    out: Vec<Word>,
    path: Vec<String>,
}

impl Words {
    fn push(&mut self, kind: WordKind, bits: u32) -> Result<(), WordsError> {
        self.out.push(Word { name: self.path.join("."), kind, bits });
        Ok(())
    }
    fn unsupported(what: &str) -> WordsError {
        WordsError(format!("{what} has no 32-bit GPU word"))
    }
}

macro_rules! unsupported {
    ($($f:ident: $t:ty),*) => {$(
        fn $f(self, _v: $t) -> Result<(), WordsError> { Err(Words::unsupported(stringify!($t))) }
    )*};
}

impl ser::Serializer for &mut Words {
    type Ok = ();
    type Error = WordsError;
    type SerializeSeq = Self;
    type SerializeTuple = Self;
    type SerializeTupleStruct = Impossible<(), WordsError>;
    type SerializeTupleVariant = Impossible<(), WordsError>;
    type SerializeMap = Impossible<(), WordsError>;
    type SerializeStruct = Self;
    type SerializeStructVariant = Impossible<(), WordsError>;

    /// Params with a human form (a track's name) serialise their GPU form here.
    fn is_human_readable(&self) -> bool {
        false
    }
    fn serialize_bool(self, v: bool) -> Result<(), WordsError> {
        self.push(WordKind::U32, v as u32)
    }
    fn serialize_u32(self, v: u32) -> Result<(), WordsError> {
        self.push(WordKind::U32, v)
    }
    fn serialize_i32(self, v: i32) -> Result<(), WordsError> {
        self.push(WordKind::I32, v as u32)
    }
    fn serialize_f32(self, v: f32) -> Result<(), WordsError> {
        self.push(WordKind::F32, v.to_bits())
    }
    unsupported!(serialize_i8: i8, serialize_i16: i16, serialize_i64: i64, serialize_u8: u8,
        serialize_u16: u16, serialize_u64: u64, serialize_f64: f64, serialize_char: char, serialize_str: &str,
        serialize_bytes: &[u8]);
    fn serialize_none(self) -> Result<(), WordsError> {
        Err(Words::unsupported("Option"))
    }
    fn serialize_some<T: ?Sized + Serialize>(self, _: &T) -> Result<(), WordsError> {
        Err(Words::unsupported("Option"))
    }
    fn serialize_unit(self) -> Result<(), WordsError> {
        Err(Words::unsupported("()"))
    }
    fn serialize_unit_struct(self, _: &'static str) -> Result<(), WordsError> {
        Err(Words::unsupported("a unit struct"))
    }
    fn serialize_unit_variant(self, _: &'static str, index: u32, _: &'static str) -> Result<(), WordsError> {
        self.push(WordKind::U32, index)
    }
    fn serialize_newtype_struct<T: ?Sized + Serialize>(self, _: &'static str, v: &T) -> Result<(), WordsError> {
        v.serialize(self)
    }
    fn serialize_newtype_variant<T: ?Sized + Serialize>(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: &T,
    ) -> Result<(), WordsError> {
        Err(Words::unsupported("an enum with data"))
    }
    fn serialize_seq(self, _: Option<usize>) -> Result<Self, WordsError> {
        self.path.push(String::new());
        Ok(self)
    }
    fn serialize_tuple(self, _: usize) -> Result<Self, WordsError> {
        self.path.push(String::new());
        Ok(self)
    }
    fn serialize_tuple_struct(self, _: &'static str, _: usize) -> Result<Self::SerializeTupleStruct, WordsError> {
        Err(Words::unsupported("a tuple struct"))
    }
    fn serialize_tuple_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeTupleVariant, WordsError> {
        Err(Words::unsupported("an enum with data"))
    }
    fn serialize_map(self, _: Option<usize>) -> Result<Self::SerializeMap, WordsError> {
        Err(Words::unsupported("a map"))
    }
    fn serialize_struct(self, _: &'static str, _: usize) -> Result<Self, WordsError> {
        Ok(self)
    }
    fn serialize_struct_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeStructVariant, WordsError> {
        Err(Words::unsupported("an enum with data"))
    }
}

impl Words {
    /// The next element of the innermost sequence: its path component counts 0, 1, ...
    fn element<T: ?Sized + Serialize>(&mut self, v: &T) -> Result<(), WordsError> {
        let last = self.path.last_mut().expect("inside a sequence");
        *last = last.parse::<usize>().map_or(0, |i| i + 1).to_string();
        v.serialize(&mut *self)
    }
}

/// Sequences and tuples (fixed-size arrays) flatten the same way.
macro_rules! sequence {
    ($($tr:ident),*) => {$(
        impl ser::$tr for &mut Words {
            type Ok = ();
            type Error = WordsError;
            fn serialize_element<T: ?Sized + Serialize>(&mut self, v: &T) -> Result<(), WordsError> {
                self.element(v)
            }
            fn end(self) -> Result<(), WordsError> {
                self.path.pop();
                Ok(())
            }
        }
    )*};
}
sequence!(SerializeSeq, SerializeTuple);

impl ser::SerializeStruct for &mut Words {
    type Ok = ();
    type Error = WordsError;
    fn serialize_field<T: ?Sized + Serialize>(&mut self, key: &'static str, v: &T) -> Result<(), WordsError> {
        self.path.push(key.to_string());
        v.serialize(&mut **self)?;
        self.path.pop();
        Ok(())
    }
    fn end(self) -> Result<(), WordsError> {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(serde::Serialize)]
    #[serde(rename_all = "snake_case")]
    enum Mode {
        #[allow(dead_code)]
        A,
        B,
    }

    #[derive(serde::Serialize)]
    struct P {
        x: f32,
        n: u32,
        on: bool,
        mode: Mode,
        arr: [f32; 2],
    }

    #[test]
    fn words_follow_declaration_order() {
        let w = to_words(&P { x: 1.5, n: 7, on: true, mode: Mode::B, arr: [2.0, 3.0] }).unwrap();
        let names: Vec<&str> = w.iter().map(|w| w.name.as_str()).collect();
        assert_eq!(names, ["x", "n", "on", "mode", "arr.0", "arr.1"]);
        let bits: Vec<u32> = w.iter().map(|w| w.bits).collect();
        assert_eq!(bits, [1.5f32.to_bits(), 7, 1, 1, 2.0f32.to_bits(), 3.0f32.to_bits()]);
        assert_eq!(w[0].kind, WordKind::F32);
        assert_eq!(w[2].kind, WordKind::U32);
    }
}
