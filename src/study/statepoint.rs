//! A point's identifying values (its signac *state point*) and its job id.
//!
//! signac names a job's directory by the MD5 of the state point encoded as
//! Python's `json.dumps(sp, sort_keys=True)` writes it: keys sorted, `", "`
//! and `": "` as separators, floats in Python's shortest round-trip `repr`
//! (`300.0`, `1e-07`, `0.2`), ASCII only. [`StatePoint::to_json`] writes
//! exactly those bytes, so that `signac.get_project(DIR)` opens a workspace
//! laid out by chanmix and finds each point under the id we gave it (checked
//! against the real signac package by `tests/e2e/study.rs`).

use crate::error::StatePointError;
use md5::{Digest, Md5};
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// A JSON value of a state point (what a config value can be).
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    /// A boolean.
    Bool(bool),
    /// An integer.
    Int(i64),
    /// A float.
    Float(f64),
    /// A string.
    Str(String),
    /// An array.
    List(Vec<Value>),
    /// A nested mapping (a dotted config key becomes nested tables).
    Map(BTreeMap<String, Value>),
}

impl Value {
    /// The state-point value of a TOML value (datetimes become strings).
    pub fn from_toml(v: &toml::Value) -> Value {
        match v {
            toml::Value::Boolean(b) => Value::Bool(*b),
            toml::Value::Integer(i) => Value::Int(*i),
            toml::Value::Float(f) => Value::Float(*f),
            toml::Value::String(s) => Value::Str(s.clone()),
            toml::Value::Datetime(d) => Value::Str(d.to_string()),
            toml::Value::Array(a) => Value::List(a.iter().map(Value::from_toml).collect()),
            toml::Value::Table(t) => Value::Map(
                t.iter()
                    .map(|(k, v)| (k.clone(), Value::from_toml(v)))
                    .collect(),
            ),
        }
    }

    /// The value as TOML, for a `--set`-style override.
    pub fn to_toml(&self) -> toml::Value {
        match self {
            Value::Bool(b) => toml::Value::Boolean(*b),
            Value::Int(i) => toml::Value::Integer(*i),
            Value::Float(f) => toml::Value::Float(*f),
            Value::Str(s) => toml::Value::String(s.clone()),
            Value::List(a) => toml::Value::Array(a.iter().map(Value::to_toml).collect()),
            Value::Map(m) => {
                toml::Value::Table(m.iter().map(|(k, v)| (k.clone(), v.to_toml())).collect())
            }
        }
    }

    fn write_json(&self, out: &mut String) {
        match self {
            Value::Bool(b) => out.push_str(if *b { "true" } else { "false" }),
            Value::Int(i) => {
                let _ = write!(out, "{i}");
            }
            Value::Float(f) => out.push_str(&python_float(*f)),
            Value::Str(s) => json_string(s, out),
            Value::List(a) => {
                out.push('[');
                for (k, v) in a.iter().enumerate() {
                    if k > 0 {
                        out.push_str(", ");
                    }
                    v.write_json(out);
                }
                out.push(']');
            }
            Value::Map(m) => write_map(m, out),
        }
    }

    /// The value as it reads in a table or a message: `300.0`, `true`, `"stokes"`.
    pub fn display(&self) -> String {
        let mut s = String::new();
        self.write_json(&mut s);
        s
    }
}

fn write_map(m: &BTreeMap<String, Value>, out: &mut String) {
    out.push('{');
    // BTreeMap orders by bytes, which for the ASCII keys of a config is
    // Python's sort by code point.
    for (k, (key, v)) in m.iter().enumerate() {
        if k > 0 {
            out.push_str(", ");
        }
        json_string(key, out);
        out.push_str(": ");
        v.write_json(out);
    }
    out.push('}');
}

/// A JSON string as Python's `json.dumps` (`ensure_ascii=True`) writes it.
fn json_string(s: &str, out: &mut String) {
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            '\u{8}' => out.push_str("\\b"),
            '\u{c}' => out.push_str("\\f"),
            c if (c as u32) < 0x20 || (c as u32) > 0x7e => {
                let mut buf = [0u16; 2];
                for u in c.encode_utf16(&mut buf) {
                    let _ = write!(out, "\\u{u:04x}");
                }
            }
            c => out.push(c),
        }
    }
    out.push('"');
}

/// A float as Python's `repr` writes it: the shortest digits that round-trip
/// (which Rust's `{:e}` also gives), in fixed notation when the decimal
/// exponent is in [-4, 16) (always with a fractional part: `300.0`), else
/// in exponent notation with a signed, at least two-digit exponent
/// (`1e-07`, `1.5e+16`). Python's json writes non-finite values as
/// `NaN`/`Infinity`, which a config never holds (validation refuses them).
pub fn python_float(v: f64) -> String {
    if v.is_nan() {
        return "NaN".into();
    }
    if v.is_infinite() {
        return if v > 0.0 { "Infinity" } else { "-Infinity" }.into();
    }
    if v == 0.0 {
        return if v.is_sign_negative() { "-0.0" } else { "0.0" }.into();
    }
    let sci = format!("{:e}", v.abs());
    let (mant, exp) = sci.split_once('e').expect("{:e} has an exponent");
    let exp: i32 = exp.parse().expect("exponent is an integer");
    let digits: String = mant.chars().filter(|c| *c != '.').collect();
    let sign = if v < 0.0 { "-" } else { "" };
    if (-4..16).contains(&exp) {
        let n = digits.len() as i32;
        let body = if exp >= 0 {
            let int_len = exp + 1;
            if n <= int_len {
                format!("{digits}{}.0", "0".repeat((int_len - n) as usize))
            } else {
                format!(
                    "{}.{}",
                    &digits[..int_len as usize],
                    &digits[int_len as usize..]
                )
            }
        } else {
            format!("0.{}{digits}", "0".repeat((-exp - 1) as usize))
        };
        format!("{sign}{body}")
    } else {
        let m = if digits.len() == 1 {
            digits
        } else {
            format!("{}.{}", &digits[..1], &digits[1..])
        };
        let es = if exp < 0 { '-' } else { '+' };
        format!("{sign}{m}e{es}{:02}", exp.abs())
    }
}

/// The identifying values of one point of a study: its axes' values, a
/// dotted config key as nested tables (`physics.contacts` becomes
/// `{"physics": {"contacts": ...}}`, since signac forbids dots in keys).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StatePoint(pub BTreeMap<String, Value>);

impl StatePoint {
    /// Sets the value at a dotted key, creating the nested tables.
    pub fn insert(&mut self, dotted: &str, v: Value) {
        let parts: Vec<&str> = dotted.split('.').collect();
        let mut m = &mut self.0;
        for p in &parts[..parts.len() - 1] {
            let e = m
                .entry(p.to_string())
                .or_insert_with(|| Value::Map(BTreeMap::new()));
            if !matches!(e, Value::Map(_)) {
                *e = Value::Map(BTreeMap::new());
            }
            m = match e {
                Value::Map(mm) => mm,
                _ => unreachable!("made a map above"),
            };
        }
        m.insert(parts[parts.len() - 1].to_string(), v);
    }

    /// The value at a dotted key.
    pub fn get(&self, dotted: &str) -> Option<&Value> {
        let mut parts = dotted.split('.');
        let mut v = self.0.get(parts.next()?)?;
        for p in parts {
            v = match v {
                Value::Map(m) => m.get(p)?,
                _ => return None,
            };
        }
        Some(v)
    }

    /// The dotted keys and values, flattened, in key order.
    pub fn flat(&self) -> Vec<(String, Value)> {
        fn walk(prefix: &str, m: &BTreeMap<String, Value>, out: &mut Vec<(String, Value)>) {
            for (k, v) in m {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                match v {
                    Value::Map(mm) => walk(&key, mm, out),
                    v => out.push((key, v.clone())),
                }
            }
        }
        let mut out = Vec::new();
        walk("", &self.0, &mut out);
        out
    }

    /// `json.dumps(sp, sort_keys=True)` of Python, byte for byte: the
    /// content of `signac_statepoint.json` and the input of the id.
    pub fn to_json(&self) -> String {
        let mut s = String::new();
        write_map(&self.0, &mut s);
        s
    }

    /// The signac job id: MD5 of [`to_json`](Self::to_json), in hex.
    pub fn id(&self) -> String {
        let d = Md5::digest(self.to_json().as_bytes());
        d.iter().map(|b| format!("{b:02x}")).collect()
    }

    /// Reads a state point from its JSON (as signac or chanmix wrote it).
    pub fn from_json(text: &str) -> Result<StatePoint, StatePointError> {
        fn conv(v: &serde_json::Value) -> Result<Value, StatePointError> {
            Ok(match v {
                serde_json::Value::Bool(b) => Value::Bool(*b),
                serde_json::Value::Number(n) => {
                    if let Some(i) = n.as_i64() {
                        // serde_json keeps `300.0` a float and `300` an integer.
                        if n.is_f64() {
                            Value::Float(n.as_f64().unwrap_or(i as f64))
                        } else {
                            Value::Int(i)
                        }
                    } else {
                        Value::Float(n.as_f64().ok_or(StatePointError::NumberOutOfRange)?)
                    }
                }
                serde_json::Value::String(s) => Value::Str(s.clone()),
                serde_json::Value::Array(a) => {
                    Value::List(a.iter().map(conv).collect::<Result<_, _>>()?)
                }
                serde_json::Value::Object(o) => Value::Map(
                    o.iter()
                        .map(|(k, v)| Ok((k.clone(), conv(v)?)))
                        .collect::<Result<_, StatePointError>>()?,
                ),
                serde_json::Value::Null => return Err(StatePointError::Null),
            })
        }
        let v: serde_json::Value = serde_json::from_str(text)?;
        match conv(&v)? {
            Value::Map(m) => Ok(StatePoint(m)),
            _ => Err(StatePointError::NotAnObject),
        }
    }

    /// One line for tables and messages: `dim=2 reynolds=300.0 seed=1`.
    pub fn label(&self) -> String {
        self.flat()
            .iter()
            .map(|(k, v)| format!("{k}={}", v.display()))
            .collect::<Vec<_>>()
            .join(" ")
    }

    /// [`label`](Self::label) with the keys in the given order (the
    /// study's axes: dim, reynolds, volume_fraction, ..., seed).
    pub fn label_in(&self, keys: &[String]) -> String {
        keys.iter()
            .filter_map(|k| self.get(k).map(|v| format!("{k}={}", v.display())))
            .collect::<Vec<_>>()
            .join(" ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floats_read_as_python_repr() {
        for (v, s) in [
            (300.0, "300.0"),
            (1e-7, "1e-07"),
            (0.2, "0.2"),
            (0.0001, "0.0001"),
            (0.00012, "0.00012"),
            (1e-5, "1e-05"),
            (1.5e-5, "1.5e-05"),
            (123456789012345.0, "123456789012345.0"),
            (1e16, "1e+16"),
            (2.5e16, "2.5e+16"),
            (1e15, "1000000000000000.0"),
            (-0.5, "-0.5"),
            (0.1 + 0.2, "0.30000000000000004"),
            (5e-324, "5e-324"),
            (1.7976931348623157e308, "1.7976931348623157e+308"),
            (0.0, "0.0"),
        ] {
            assert_eq!(python_float(v), s, "{v:e}");
        }
    }

    #[test]
    fn json_and_id_match_signac() {
        // calc_id of signac 2.4.1 for this state point (computed with the
        // real package: python -c 'import signac.job; ...').
        let mut sp = StatePoint::default();
        sp.insert("reynolds", Value::Float(300.0));
        sp.insert("dt", Value::Float(1e-7));
        sp.insert("dim", Value::Int(2));
        sp.insert("contacts", Value::Bool(true));
        sp.insert("seed", Value::Int(1));
        sp.insert("name", Value::Str("a".into()));
        assert_eq!(
            sp.to_json(),
            r#"{"contacts": true, "dim": 2, "dt": 1e-07, "name": "a", "reynolds": 300.0, "seed": 1}"#
        );
        assert_eq!(sp.id(), "58158113306d433f72b5d33f960148fe");
        assert_eq!(StatePoint::from_json(&sp.to_json()).unwrap(), sp);
    }

    #[test]
    fn dotted_keys_nest() {
        let mut sp = StatePoint::default();
        sp.insert("physics.contacts", Value::Bool(false));
        sp.insert("physics.drag", Value::Str("stokes".into()));
        sp.insert("seed", Value::Int(3));
        assert_eq!(
            sp.to_json(),
            r#"{"physics": {"contacts": false, "drag": "stokes"}, "seed": 3}"#
        );
        assert_eq!(sp.get("physics.drag"), Some(&Value::Str("stokes".into())));
        assert_eq!(
            sp.label(),
            "physics.contacts=false physics.drag=\"stokes\" seed=3"
        );
    }
}
