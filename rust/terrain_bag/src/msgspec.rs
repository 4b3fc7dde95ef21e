//! ROS message md5 sums and full definitions, computed from `.msg` text as `genmsg` does, so bags
//! written here are accepted by roscpp/rospy subscribers (they compare the md5 sum) and by
//! `rostopic echo` (it rebuilds the classes from the full definition).

use md5::{Digest, Md5};
use std::collections::HashMap;

const BUILTINS: &[&str] = &[
    "bool", "byte", "char", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64", "float32",
    "float64", "string", "time", "duration",
];

#[derive(Debug, thiserror::Error)]
pub enum MsgSpecError {
    #[error("message type {0} is used but its definition was not given")]
    Missing(String),
    #[error("bad line in {0}: {1:?}")]
    BadLine(String, String),
}

/// A message type with its md5 sum and full definition, ready for a bag connection header.
#[derive(Debug, Clone)]
pub struct MsgSpec {
    name: String,
    md5sum: String,
    full_definition: String,
}

enum Line {
    Constant { ty: String, name: String, value: String },
    Field { ty: String, name: String },
}

fn package_of(name: &str) -> &str {
    name.split('/').next().unwrap_or("")
}

/// The base type of a field without array brackets, resolved to `pkg/Type` where it is a message.
fn resolve(base: &str, in_package: &str) -> Option<String> {
    if BUILTINS.contains(&base) {
        None
    } else if base == "Header" {
        Some("std_msgs/Header".into())
    } else if base.contains('/') {
        Some(base.to_string())
    } else {
        Some(format!("{in_package}/{base}"))
    }
}

fn parse(type_name: &str, text: &str) -> Result<Vec<Line>, MsgSpecError> {
    let mut lines = Vec::new();
    for raw in text.lines() {
        let trimmed = raw.trim();
        if trimmed.is_empty() || trimmed.starts_with('#') {
            continue;
        }
        let bad = || MsgSpecError::BadLine(type_name.to_string(), raw.to_string());
        // As genmsg: whether a line is a constant is decided with its comment stripped.
        let code = trimmed.split('#').next().unwrap_or("").trim();
        let mut parts = code.splitn(2, char::is_whitespace);
        let ty = parts.next().ok_or_else(bad)?.to_string();
        let rest = parts.next().ok_or_else(bad)?.trim();
        if let Some((name, value)) = rest.split_once('=') {
            // String constants keep everything after '=' in the raw line ('#' included).
            let value = if ty == "string" {
                trimmed.split_once('=').map(|(_, v)| v.trim()).unwrap_or("")
            } else {
                value.trim()
            };
            lines.push(Line::Constant { ty, name: name.trim().to_string(), value: value.to_string() });
        } else {
            lines.push(Line::Field { ty, name: rest.to_string() });
        }
    }
    Ok(lines)
}

fn base_type(ty: &str) -> &str {
    ty.split('[').next().unwrap_or(ty)
}

fn md5_of(name: &str, texts: &HashMap<&str, &str>, memo: &mut HashMap<String, String>) -> Result<String, MsgSpecError> {
    if let Some(m) = memo.get(name) {
        return Ok(m.clone());
    }
    let text = texts.get(name).ok_or_else(|| MsgSpecError::Missing(name.to_string()))?;
    let lines = parse(name, text)?;
    let mut out = Vec::new();
    for l in &lines {
        if let Line::Constant { ty, name, value } = l {
            out.push(format!("{ty} {name}={value}"));
        }
    }
    for l in &lines {
        if let Line::Field { ty, name: field } = l {
            match resolve(base_type(ty), package_of(name)) {
                None => out.push(format!("{ty} {field}")),
                Some(sub) => out.push(format!("{} {field}", md5_of(&sub, texts, memo)?)),
            }
        }
    }
    let digest = Md5::digest(out.join("\n").trim().as_bytes());
    let hex: String = digest.iter().map(|b| format!("{b:02x}")).collect();
    memo.insert(name.to_string(), hex.clone());
    Ok(hex)
}

/// Message types a type depends on, depth-first in order of first use (as `genmsg` lists them).
fn dependencies(name: &str, texts: &HashMap<&str, &str>, seen: &mut Vec<String>) -> Result<(), MsgSpecError> {
    let text = texts.get(name).ok_or_else(|| MsgSpecError::Missing(name.to_string()))?;
    for l in parse(name, text)? {
        if let Line::Field { ty, .. } = l {
            if let Some(sub) = resolve(base_type(&ty), package_of(name)) {
                if !seen.contains(&sub) {
                    seen.push(sub.clone());
                    dependencies(&sub, texts, seen)?;
                }
            }
        }
    }
    Ok(())
}

impl MsgSpec {
    /// `name` is `pkg/Type`; `texts` holds the `.msg` text of it and of every type it uses.
    pub fn new(name: &str, texts: &[(&str, &str)]) -> Result<Self, MsgSpecError> {
        let map: HashMap<&str, &str> = texts.iter().copied().collect();
        let md5sum = md5_of(name, &map, &mut HashMap::new())?;
        let mut deps = Vec::new();
        dependencies(name, &map, &mut deps)?;
        let mut full = map[name].to_string();
        for dep in deps {
            full.push_str("\n================================================================================\n");
            full.push_str(&format!("MSG: {dep}\n"));
            full.push_str(map[dep.as_str()]);
        }
        Ok(MsgSpec { name: name.to_string(), md5sum, full_definition: full })
    }
    pub fn name(&self) -> &str {
        &self.name
    }
    pub fn md5sum(&self) -> &str {
        &self.md5sum
    }
    pub fn full_definition(&self) -> &str {
        &self.full_definition
    }
}
